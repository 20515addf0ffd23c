"""The library's exception hierarchy.

Every error raised on purpose by nftsmc-pin derives from :class:`NftsmcError`, so a
caller can catch the library's failures in one clause. Each class also derives from the
built-in exception a Python user would expect (``FileNotFoundError``, ``ValueError``),
so generic handlers keep working.
"""

from __future__ import annotations

from concurrent.futures.process import BrokenProcessPool


class NftsmcError(Exception):
    """Base class of every error raised by nftsmc-pin."""


class ModelError(NftsmcError):
    """A robot model could not be loaded or is not one the library can control."""


class URDFNotFoundError(ModelError, FileNotFoundError):
    """The URDF file does not exist or is not a file."""


class URDFParseError(ModelError, ValueError):
    """The URDF file is not well-formed XML, or uses forbidden XML features."""


class URDFModelError(ModelError, ValueError):
    """The XML is well formed but Pinocchio (urdfdom) cannot build a model from it."""


class UnsupportedModelError(ModelError, ValueError):
    """The model is valid but outside what the library supports (floating base, no joint)."""


class UnsafeMeshPathError(URDFModelError):
    """A mesh or texture path of the URDF resolves outside the robot's package folders."""


class ModelWarning(UserWarning):
    """A robot description loaded, or shown, despite a problem the caller chose to allow."""


class InvalidGainError(NftsmcError, ValueError):
    """A controller gain or parameter violates its constraint."""


class InvalidInputError(NftsmcError, ValueError):
    """An argument has the wrong size, type or value (states, references, options)."""


class NonFiniteInputError(InvalidInputError):
    """An argument contains NaN or infinity."""


class InsufficientMemoryError(InvalidInputError, MemoryError):
    """A run would need more memory than the machine has available (checked before it starts).

    Attributes:
        needed: the estimated size [bytes].
        available: the memory available when checked [bytes].
    """

    def __init__(self, message, *, needed: int, available: int):
        super().__init__(message)
        self.needed, self.available = needed, available


class MissingExtraError(NftsmcError, ImportError):
    """An optional dependency is not installed; the message names the extra to install."""


class NumericalError(NftsmcError, ArithmeticError):
    """A computation left the range of float64 (overflow to infinity or NaN) on finite input."""


class SimulationDivergedError(NumericalError):
    """A closed-loop run left the finite range (or the velocity bound) and was stopped.

    Attributes:
        time: the simulated time at which the divergence was detected [s].
        joint: the name of the first joint whose state diverged.
        q, v: the plant state at that moment (as far as it was finite).
        result: the run recorded up to that moment (a :class:`~nftsmc_pin.sim.loop.Result`).
    """

    def __init__(self, message, *, time, joint, q, v, result=None):
        super().__init__(message)
        self.time, self.joint, self.q, self.v, self.result = time, joint, q, v, result


class RunFailedError(NftsmcError, RuntimeError):
    """The inputs were valid but the work failed: a run diverged, every run of a study failed.

    The command line exits with code 1 on it (2 for invalid inputs).
    """


class DiscretizationWarning(UserWarning):
    """A controller is sampled too slowly for its own dynamics (e.g. an unstable boundary layer)."""


class DefaultGainsWarning(UserWarning):
    """A law built without gains got no gains designed for its robot (fixed defaults used)."""


class ReferenceWarning(UserWarning):
    """The default reference was moved or shrunk so that the robot's effort limits hold it."""


class BudgetError(InvalidInputError):
    """An uncertainty budget is malformed (inverted range, negative mass, unknown frame)."""


class DesignError(NftsmcError, ValueError):
    """A robust design is impossible on this budget (the message says which condition failed)."""


class IdentificationError(InvalidInputError):
    """A log cannot tell a parameter asked for (the message names it and says why)."""


# -- studies: results folders and engines -------------------------------------------------


class StudyLockedError(NftsmcError, RuntimeError):
    """A study's output folder is in use by another running study (its PID is named)."""


class ResultsWriteError(NftsmcError, OSError):
    """An output could not be written (e.g. a full disk); the message names the file.

    What is on disk is whole: a study's results file cut back to its last whole line, any
    other file left as it was before the write.
    """


class EngineUnavailableError(NftsmcError, ConnectionError):
    """A study engine could not start (e.g. no Dask scheduler at the given address)."""


class WorkerDiedError(NftsmcError, BrokenProcessPool):
    """A worker process of a study died (killed, out of memory); finished rows are kept."""


class ResultsFileWarning(UserWarning):
    """Lines of a resumed results file were set aside (not rows of this study); runs redone."""


class EngineNotice(UserWarning):
    """Which engine a study runs on, when it is not the one named (``auto``, a fallback)."""


class WorkNotice(UserWarning):
    """How long a study's work will take, said once before it starts when over a minute."""


class CacheWarning(UserWarning):
    """numba could not write its cache where it looks: the kernels are cached elsewhere."""


# -- runs on a robot ------------------------------------------------------------------------


class RobotError(NftsmcError, ConnectionError):
    """A robot could not be started or stopped answering (its process ended, it timed out)."""


class SafetyWarning(UserWarning):
    """A check of the safety layer at level ``warn`` saw a violation (said once per check)."""


class RobotInterrupted(KeyboardInterrupt):
    """Ctrl-C stopped a run on a robot, after its safe stop; ``result`` is its log up to then.

    A :class:`KeyboardInterrupt` (not an :class:`NftsmcError`): code that lets Ctrl-C through
    still stops.

    Attributes:
        result: the run recorded up to the interruption (a :class:`~nftsmc_pin.sim.result.Result`).
    """

    def __init__(self, message, *, result=None):
        super().__init__(message)
        self.result = result
