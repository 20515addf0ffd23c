r"""The contract every controller shares.

Validation, shapes, the tangent-space error and the single RNEA call that turns a
commanded acceleration into torques.

All the library's laws have the computed-torque form

.. math::

    \tau = M(q)\, a_{cmd} + C(q, v)\, v + G(q) = \mathrm{RNEA}(q, v, a_{cmd}),

where only the commanded acceleration ``a_cmd`` differs between laws. Writing the paper's
B = M⁻¹ and F = −M⁻¹(C v + G), its τ = B⁻¹[q̈_d − F − ...] is exactly this: one RNEA call,
no matrix inverse. The tracking error lives in the tangent space,
e = q ⊖ q_ref = ``pin.difference(model, q_ref, q)`` and ė = v − v_ref, so continuous
joints (two configuration coordinates, one velocity) work like any other.

Sizes: ``q`` and ``q_ref`` have ``model.nq`` entries; ``v``, ``v_ref``, ``a_ref`` and the
returned torque ``model.nv``. Units: [rad] or [m], [rad/s] or [m/s], [rad/s^2] or
[m/s^2], and [N m] or [N].

Inputs are real numbers (NumPy arrays of any real dtype, lists, tuples); None, booleans,
complex numbers and text are refused. On models with continuous (or spherical, planar)
joints, ``q`` and ``q_ref`` are configurations whose (cos θ, sin θ) pairs must be unit
vectors: a norm within 1e-6 of 1 is normalised, anything further refused
(:mod:`nftsmc_pin.model.configuration`), so the torque never scales with the norm.
"""

from __future__ import annotations

import math
from typing import ClassVar

import numpy as np
import pinocchio as pin

from ..checks import as_vector, effort_limits, flag, gain_vector, positive_number, require
from ..exceptions import InvalidGainError, InvalidInputError, NumericalError, UnsupportedModelError
from ..model.configuration import UnitBlocks
from ..model.dynamics import joint_dynamics_torque, urdf_joint_dynamics
from ..model.dynamics import joint_of_dof as _joint_of_dof
from . import layout, suited

_STATE_NAMES = ("q", "v", "q_ref", "v_ref", "a_ref")
_HUGE = 1e6  # an error, rate or acceleration beyond this is not one of a working loop
#: Attributes rebuilt, not copied, when a controller is copied or unpickled: views into
#: its own arrays, Pinocchio's workspace, the compiled kernels.
_DERIVED = ("data", "_a_cmd", "_units", "_step", "_batch", "_ones")


class Controller:
    """Base class of the library's compiled laws: a torque controller on a Pinocchio model.

    A law subclass sets :attr:`KERNEL` (its id in :mod:`.kernels`), :attr:`key` (its name
    in :mod:`.registry`) and :attr:`name`, and fills ``self._gains`` (one row per
    parameter, one column per joint) and ``self.gains`` in its constructor. A law of your
    own need not subclass it: any class built as ``Law(model, **gains)`` with a
    ``compute(q, v, q_ref, v_ref, a_ref)`` method runs in simulations and studies.

    Copies (``copy.copy``, ``copy.deepcopy``, pickling) are independent controllers that
    compute exactly what the original computes. One controller keeps per-call state (the
    last call's diagnostics, Pinocchio's workspace), so it serves one thread at a time:
    give each thread its own copy (a simulation refuses a controller already running in
    another one).

    Args:
        model: the controller's nominal model (the plant may differ).
        torque_limit: ``None`` (no saturation, the default), ``"urdf"`` for the model's
            ``effortLimit`` (0 meaning unlimited), or a scalar or length-nv array of
            positive limits [N m] or [N]; the torque is clipped to ±limit.
        joint_dynamics: whether the law feeds forward the URDF's joint damping b and
            Coulomb friction F_c (``<dynamics damping friction>``, which our plants apply):
            τ = M a_cmd + C v + G + b v_r + F_c tanh(v_r / v_s), v_s = 1e-3 rad/s, the
            plant's own friction law at the velocity the sliding surface asks for,
            v_r = v_ref + ė*(e) with s(e, ė*) = 0 (:meth:`surface_rate`; computed torque
            takes its PD loop's ė* = −(k_p / k_d) e). The rest, −b (v − v_r) −
            F_c (tanh(v / v_s) − tanh(v_r / v_s)), then has the sign of −s on each joint:
            it drives the joint towards the surface instead of holding it off it. At the
            measured velocity v instead, a light joint whose damping acts faster than the
            control period (dt b / J > 1: xArm 7's last joint has 15) would lose most of
            what the law commands between samples; at v_ref alone the rest −b ė fights the
            surface's −λ e and a heavily damped joint barely moves towards its reference.
            Default True; nothing changes on a URDF without them. False: the rigid-body
            model only (the URDF's friction is then a disturbance).
    """

    #: The law's id in the compiled kernels (:mod:`nftsmc_pin.controllers.kernels`).
    KERNEL: int
    #: The law's name in the registry and in studies' tables (``"nftsmc"``).
    key = "controller"
    #: The law's name in results and figures (``"NFTSMC"``).
    name = "controller"
    #: The gains used for those not given when some are (``{}``: none).
    FIXED_GAINS: ClassVar[dict] = {}
    #: Whether the robust design gives this law's gains when none is given (:mod:`.suited`).
    DESIGNED = False
    #: Where the gains came from: given, designed for this robot, or fixed defaults.
    gains_source = suited.GIVEN
    #: The unit of the law's sliding variable s (for figures).
    sliding_unit = ""
    #: Whether the torque's RNEA is at another state than the sampled one (:meth:`torque_state`).
    _hold = False
    #: The compiled kernels (:mod:`.kernels`), bound by :mod:`.registry` when the package
    #: loads (the kernels import the laws' compiled parts, so this module cannot import them).
    _kernels = None

    def __init__(self, model: pin.Model, *, torque_limit=None, joint_dynamics=True):
        if not isinstance(model, pin.Model):
            raise InvalidInputError(
                f"{type(self).__name__}: model must be a pinocchio.Model (see load_model); "
                f"got {type(model).__name__}"
            )
        if model.nv == 0:
            raise UnsupportedModelError(f"{type(self).__name__}: the model has no joint to control")
        self.model = model
        self.nq, self.nv = model.nq, model.nv
        self._LAW = self.KERNEL
        # Every joint whose nq equals its nv is a vector space in Pinocchio (revolute,
        # prismatic, ...), where q ⊖ q_ref = q - q_ref: the kernel subtracts itself.
        self._vector_space = model.nq == model.nv
        self._out = np.zeros((layout.N_ROWS, self.nv))
        self._last_q = np.zeros(self.nq)
        self._torque_limit = effort_limits(type(self).__name__, "torque_limit", model,
                                           torque_limit, error=InvalidGainError)
        self._torque_floor = None if self._torque_limit is None else -self._torque_limit
        self.joint_dynamics = flag(type(self).__name__, "joint_dynamics", joint_dynamics)
        self._friction = urdf_joint_dynamics(model) if joint_dynamics else None
        #: The last call's feed-forward of the URDF's joint dynamics [N m] (zeros: none).
        self.joint_dynamics_feed = np.zeros(model.nv)
        self.guard_hits = 0
        self.calls = 0
        self._bind()

    def _bind(self) -> None:
        """Make the attributes derived from the others (:data:`_DERIVED`)."""
        self.data = self.model.createData()
        self._a_cmd = self._out[layout.A_CMD]
        self._units = None if self._vector_space else UnitBlocks(self.model)
        self._step, self._batch = self._kernels.control_step, self._kernels.control_batch
        self._ones = np.ones(self.nv)

    def _chosen(self, **given) -> list:
        """The gains to build with, in the order given (:func:`.suited.choose`)."""
        chosen, self.gains_source = suited.choose(self, given)
        return [chosen[name] for name in given]

    # -- copies ---------------------------------------------------------------------------
    def __getstate__(self) -> dict:
        """The state to copy or pickle: everything but :data:`_DERIVED`."""
        return {k: v for k, v in self.__dict__.items() if k not in _DERIVED}

    def __setstate__(self, state: dict) -> None:
        self.__dict__.update(state)
        self._bind()

    def __copy__(self):
        """An independent controller: its own arrays and workspace, the same model."""
        state = {k: (v.copy() if isinstance(v, np.ndarray) else v)
                 for k, v in self.__getstate__().items()}
        state["gains"] = dict(self.gains)
        copy = object.__new__(type(self))
        copy.__setstate__(state)
        return copy

    # -- the hot path -------------------------------------------------------------------
    def compute(self, q, v, q_ref, v_ref, a_ref) -> np.ndarray:
        """Torque command τ for the measured state (q, v) and the reference (q_ref, v_ref, a_ref).

        Raises:
            InvalidInputError: an argument has the wrong size (the message gives both).
            NonFiniteInputError: an argument contains NaN or infinity (it is named).
            NumericalError: the law overflowed float64 at this (finite) state.
        """
        if not self._vector_space:
            return self._compute_checked(q, v, q_ref, v_ref, a_ref)
        try:
            code = self._step(self._LAW, q, q_ref, v, v_ref, a_ref, self._gains, self._out, True)
        except TypeError:  # not float64 vectors (lists, ints, read-only): convert, retry
            return self._compute_checked(q, v, q_ref, v_ref, a_ref)
        if code < 0:
            self._diagnose(code, q, v, q_ref, v_ref, a_ref)
        self.guard_hits += code
        self.calls += 1
        return self._torque(q, v, v_ref)

    def _torque(self, q, v, v_ref) -> np.ndarray:
        # computed torque's mid-period state with a hold, else the sampled one
        at = self.torque_state(q, v, self._out) if self._hold else (q, v)
        tau = pin.rnea(self.model, self.data, at[0], at[1], self._a_cmd)
        # One cheap check: the sum of τ is finite unless an entry is not (or all add up to
        # beyond 1.8e308, where the diagnosis below lets it pass). No overflow warning either.
        if not math.isfinite(tau.dot(self._ones)) and not np.isfinite(tau).all():
            raise NumericalError(self._overflowed(tau, q, v, at))
        if self._friction is not None:
            self.joint_dynamics_feed = self._feed(v_ref, self._out[layout.E])
            tau += self.joint_dynamics_feed
        if self._torque_limit is not None:  # in place, bounds made once: np.clip costs more
            np.minimum(tau, self._torque_limit, out=tau)
            np.maximum(tau, self._torque_floor, out=tau)
        return tau

    def _overflowed(self, tau, q, v, at) -> str:
        """The message of a torque that overflowed float64, naming the state RNEA took."""
        def listed(x):
            return np.asarray(x).tolist()
        state = f"q = {listed(q)}, v = {listed(v)}"
        if self._hold:  # (computed torque's: the state half a period ahead)
            state = (f"the mid-period state q_m = {listed(at[0])}, v_m = {listed(at[1])} "
                     f"(of the sampled {state}, hold period {self.hold_period:g} s)")
        return (f"{self.name}: the torque M a_cmd + C v + G overflowed float64 (RNEA) at "
                f"{state}, with the commanded acceleration a_cmd = {self._a_cmd.tolist()}: "
                f"tau = {tau.tolist()}; a_cmd or v is too large for this model")

    def add_joint_dynamics(self, v_ref: np.ndarray, tau: np.ndarray, e: np.ndarray) -> None:
        """Add the URDF's joint dynamics the law feeds forward (``joint_dynamics``) to ``tau``.

        For the batched simulator, whose torques are RNEA's of :meth:`control_batch`'s
        a_cmd: ``v_ref`` is (B, nv) or (1, nv), ``tau`` and the errors ``e`` (B, nv);
        ``tau`` is updated in place.
        """
        if self._friction is not None:
            tau += self._feed(v_ref, e)

    def _feed(self, v_ref: np.ndarray, e: np.ndarray) -> np.ndarray:
        """The URDF's joint dynamics at the velocity the surface asks for, v_ref + ė*(e) [N m]."""
        return joint_dynamics_torque(v_ref + self.surface_rate(e), *self._friction)

    def surface_rate(self, e: np.ndarray) -> np.ndarray:
        """ė*(e): the error rate on the sliding surface at the error e, s(e, ė*) = 0 [rad/s].

        The laws whose surface is s = f(e) + ė (SMC, TSMC) give ė* = −f(e); NFTSMC
        inverts its g; computed torque has its own. The URDF's joint dynamics are fed forward at
        v_r = v_ref + ė*(e) (``joint_dynamics``). Arrays of any shape ending in nv.
        """
        return -self.sliding_surface(self.gains, e, 0.0 * e)[0]

    def _compute_checked(self, q, v, q_ref, v_ref, a_ref) -> np.ndarray:
        """The slow path: convert and check every argument, then run the law."""
        q = as_vector("q", q, self.nq)
        v = as_vector("v", v, self.nv)
        q_ref = as_vector("q_ref", q_ref, self.nq)
        v_ref = as_vector("v_ref", v_ref, self.nv)
        a_ref = as_vector("a_ref", a_ref, self.nv)
        if self._vector_space:
            code = self._step(self._LAW, q, q_ref, v, v_ref, a_ref, self._gains, self._out, True)
        else:
            q = self._units.check(self.name, "q", q)
            q_ref = self._units.check(self.name, "q_ref", q_ref)
            error = pin.difference(self.model, q_ref, q)
            code = self._step(self._LAW, error, q_ref, v, v_ref, a_ref, self._gains, self._out,
                              False)
            self._last_q[:] = q
        if code < 0:
            self._diagnose(code, q, v, q_ref, v_ref, a_ref)
        self.guard_hits += code
        self.calls += 1
        return self._torque(q, v, v_ref)

    def _diagnose(self, code, *state):
        if code in (layout.BAD_SIZE, layout.NONFINITE_INPUT):
            sizes = (self.nq, self.nv, self.nq, self.nv, self.nv)
            for name, value, size in zip(_STATE_NAMES, state, sizes, strict=True):
                as_vector(name, value, size)  # raises, naming the argument
        raise NumericalError(self._overflow_message(*state))

    def _overflow_message(self, q, v, q_ref, v_ref, a_ref) -> str:
        """Say which term of the law left float64, at which joint, and why."""
        q, v = np.asarray(q, dtype=float), np.asarray(v, dtype=float)
        q_ref, v_ref = np.asarray(q_ref, dtype=float), np.asarray(v_ref, dtype=float)
        a_ref = np.asarray(a_ref, dtype=float)
        with np.errstate(all="ignore"):
            e = q - q_ref if self._vector_space else pin.difference(self.model, q_ref, q)
            ed = v - v_ref
            terms = self._terms(e, ed)
        state = f"q = {q.tolist()}, v = {v.tolist()}"
        bad = [(i, label, value, gains) for label, value, gains in terms
               for i in np.flatnonzero(~np.isfinite(value))]
        if not bad:  # only their sum (with a_ref) overflowed
            return (f"{self.name}: the commanded acceleration overflowed float64 at {state} "
                    f"(e = {e.tolist()}, ė = {ed.tolist()}, a_ref = {a_ref.tolist()})")
        i, label, _, gains = min(bad, key=lambda item: item[0])
        joint = self.model.names[_joint_of_dof(self.model, int(i))]
        named = ", ".join(f"{g} = {self.gains[g][i]:g}" for g in gains)
        big = [f"{n} = {x[i]:g}" for n, x in (("e", e), ("ė", ed), ("a_ref", a_ref))
               if abs(x[i]) > _HUGE]
        if big:
            cause = (f"the state is far out of range ({', '.join(big)}): are the state and "
                     "the references in the model's units?")
        else:
            cause = (f"at a moderate state (e = {e[i]:g}, ė = {ed[i]:g}) the gains ({named}) "
                     "are too large for float64")
        return (f"{self.name}: the control law overflowed float64 at joint {joint!r} (dof "
                f"{int(i)}): {label} is not finite; {cause}. State: {state}")

    def _terms(self, e: np.ndarray, ed: np.ndarray) -> list:
        """The law's intermediate terms, (label, per-joint values, gain names) each."""
        return []

    # -- diagnostics ----------------------------------------------------------------------
    @property
    def sliding_variable(self) -> np.ndarray:
        """The sliding variable s of the last :meth:`compute` call (a copy), size nv."""
        return self._out[layout.S].copy()

    @property
    def error(self) -> np.ndarray:
        """The tracking error e = q ⊖ q_ref of the last call (a copy), size nv."""
        return self._out[layout.E].copy()

    @property
    def error_rate(self) -> np.ndarray:
        """The velocity error ė = v − v_ref of the last call (a copy), size nv."""
        return self._out[layout.ED].copy()

    @property
    def commanded_acceleration(self) -> np.ndarray:
        """a_cmd of the last call, whose RNEA torque :meth:`compute` returned (a copy).

        With a hold (computed torque's ``hold_period``) it is the mid-period a_cmd =
        q̈_ref − k_p e_m − k_d ė_m, and the torque RNEA(q_m, v_m, a_cmd) is taken at the
        mid-period state (q_m, v_m), not at the sampled (q, v) [rad/s²].
        """
        return self._a_cmd.copy()

    def reset(self) -> None:
        """Clear the counters (``calls``, ``guard_hits``) and the last-call diagnostics."""
        self._out[:] = 0.0
        self.guard_hits = 0
        self.calls = 0

    def _last_state(self) -> tuple[np.ndarray, np.ndarray]:
        q = self._out[layout.Q].copy() if self._vector_space else self._last_q.copy()
        return q, self._out[layout.V].copy()

    # -- for loops and the robust design -------------------------------------------------
    def sliding_view(self) -> np.ndarray:
        """The row each :meth:`compute` writes s into: a live view, for loops that log s."""
        return self._out[layout.S]

    def batch_kernel(self) -> tuple:
        """(kernel, law id, gains): :meth:`control_batch` as ``kernel(law, ..., gains, ...)``.

        For a loop that calls it every step: bound once, no Python call in between.
        """
        return self._batch, self._LAW, self._gains

    def control_batch(self, q, q_ref, v, v_ref, a_ref, out, codes, alive, guard_hits) -> int:
        """The compiled law for a batch of states, on vector-space models (no RNEA).

        ``q``, ``v`` are (B, nv), the references (B, nv) or (1, nv); ``out`` is
        (N_ROWS, B, nv) (see :mod:`.layout`), ``codes`` (B,) each state's code, ``alive``
        (B,) which states to evaluate, ``guard_hits`` (B,) summed into. Returns how many
        states failed. The arithmetic is :meth:`compute`'s, state by state.
        """
        return self._batch(self._LAW, q, q_ref, v, v_ref, a_ref, self._gains, out, codes,
                           alive, guard_hits)

    def torque_state(self, q, v, out) -> tuple:
        """The state (q, v) whose RNEA of the rows ``out``'s a_cmd is the torque.

        The sampled state itself; computed torque with a hold period predicts it half a
        period ahead. ``out`` is :meth:`compute`'s rows or :meth:`control_batch`'s.
        """
        return q, v

    def use_period(self, dt: float) -> None:
        """Learn the control period dt [s] of the run about to start (runs call it).

        Nothing for most laws; computed torque compensates its hold (``hold_period``).
        """

    # -- construction helpers ---------------------------------------------------------------
    def _gain(self, name: str, value) -> np.ndarray:
        return gain_vector(type(self).__name__, name, value, self.nv)

    def _require(self, name: str, values: np.ndarray, ok: np.ndarray, constraint: str) -> None:
        require(type(self).__name__, name, values, ok, constraint)

    @property
    def torque_limit(self) -> np.ndarray | None:
        """The saturation applied to every torque (inf where unlimited), or None."""
        return None if self._torque_limit is None else self._torque_limit.copy()

    def __repr__(self) -> str:
        return f"{type(self).__name__}(nq={self.nq}, nv={self.nv})"


class BoundaryLayerController(Controller):
    """A controller whose switching term is K sat(s/φ) (SMC, TSMC): gains ``K`` and ``phi``."""

    def sampling_ratio(self, dt: float) -> float:
        """The product dt K/φ (largest over the joints); the layer is stable at dt below 2.

        Inside the layer, with an exact model, the law makes ṡ = −(K/φ) s; held over each
        period dt this becomes s_{k+1} ≈ (1 − dt K/φ) s_k, which alternates and grows for
        dt K/φ > 2 (the torque then switches sign every period: chattering).

        Raises:
            InvalidInputError: ``dt`` is not a finite number > 0 [s].
        """
        period = positive_number(self.name, "dt", dt, "s")
        return float(np.max(self.gains["K"] / self.gains["phi"]) * period)
