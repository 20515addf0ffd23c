r"""Computed-torque (inverse dynamics) PD control, a familiar baseline for studies.

One file holds the law: its "surface" (:func:`surface`: s = ė, reported for comparison),
its compiled law for one joint (:func:`joint`, the plain law or its mid-period form that
compensates the zero-order hold), its class with its default gains, and its kernel id.
"""

from __future__ import annotations

from typing import ClassVar

import numba as nb
import numpy as np
import pinocchio as pin

from ..checks import positive_number
from ..exceptions import InvalidInputError
from . import base, layout
from .suited import DEFAULT

#: The law's id in the compiled kernels.
KERNEL = 3
#: ``hold_period``'s default: the control period of the run the law serves.
RUN_PERIOD = "dt"
#: The rows of ``out`` where the mid-period law writes the state predicted half a period
#: ahead, q_m = q + δq (on vector-space joints) and v_m = v + a h/2, and the step
#: δq = v h/2 + a h²/8 [rad] itself (for manifold joints: q_m = q ⊕ δq).
QM, VM, DQ = layout.EXTRA, layout.EXTRA + 1, layout.EXTRA + 2


def surface(e, ed):
    """The reported variable's two parts, s = f(e) + g(ė) = 0 + ė (numbers or arrays)."""
    return 0.0 * e, ed


@nb.njit(inline="always", **layout.OPTIONS)
def joint(e, ed, a_ref, gains, i, out):
    """Joint i's commanded acceleration and s (and 0 guard hits).

    ``gains[:, i]`` = kp, kd, h (the hold period [s]; 0: the plain law). With h > 0 the
    law is evaluated half a period ahead (:class:`ComputedTorque`); it reads the state
    from ``out[Q, i]``, ``out[V, i]`` and writes q_m, v_m and δq into rows :data:`QM`,
    :data:`VM`, :data:`DQ` (q_m is meaningless where ``out[Q]`` holds the error: manifolds).
    """
    kp, kd = gains[0, i], gains[1, i]
    a = a_ref - kp * e - kd * ed
    h = gains[2, i]
    if h == 0.0:
        return a, ed, 0
    feedback = a - a_ref  # e and ė move by ė h/2 + (a − a_ref) h²/8 and (a − a_ref) h/2
    e_mid = e + 0.5 * h * ed + 0.125 * h * h * feedback
    ed_mid = ed + 0.5 * h * feedback
    dq = 0.5 * h * out[layout.V, i] + 0.125 * h * h * a
    out[QM, i] = out[layout.Q, i] + dq
    out[VM, i] = out[layout.V, i] + 0.5 * h * a
    out[DQ, i] = dq
    return a_ref - kp * e_mid - kd * ed_mid, ed, 0


class ComputedTorque(base.Controller):
    r"""Computed-torque control: feedback linearisation with a PD loop per joint.

    .. math::

        a_{cmd} = \ddot q_{ref} - k_p e - k_d \dot e, \qquad \tau = M a_{cmd} + C v + G,

    with e = q ⊖ q_ref and ė = v − v_ref. On the nominal plant each joint's error follows
    ë + k_d ė + k_p e = 0. Its :attr:`sliding_variable` reports ė.

    A digital loop holds τ over the control period h while the state moves, so the plant
    gets the torque of the period's start, not its average: an error first order in h,
    large on light joints (a small torque error is a large acceleration). With a hold
    period h the law is evaluated at the period's mid-point instead, at the state and
    reference predicted half a period ahead (a = a_cmd above, the reference by Taylor):

    .. math::

        q_m = q \oplus (v h/2 + a h^2/8), \quad v_m = v + a h/2, \quad
        e_m = e + \dot e\, h/2 + (a - \ddot q_{ref}) h^2/8, \quad
        \dot e_m = \dot e + (a - \ddot q_{ref}) h/2,

        \tau = \mathrm{RNEA}(q_m, v_m, \ddot q_{ref} - k_p e_m - k_d \dot e_m),

    the torque needed at the period's mid-point: the period's average to second order in
    h, but for the reference's jerk (q̈_ref is held: its change enters as d³q_ref/dt³ h/2).
    The URDF's joint dynamics are still fed forward at the sampled state; the reported e,
    ė and s are the sampled ones.

    Args:
        model: nominal model.
        kp: stiffness gain >= 0 [1/s^2].
        kd: damping gain >= 0 [1/s].
        torque_limit: see :class:`~nftsmc_pin.controllers.base.Controller`.
        hold_period: the period h [s] the torque is held for: ``"dt"`` (the default), the
            control period of the run the law serves (every run of the library sets it:
            ``simulate``, the batched engine, the MuJoCo plant, ``control_loop``): before the
            law's first run, :meth:`compute` evaluates the plain law; after a run, it keeps
            that run's h (a used law and a fresh one then differ outside a run); a finite
            number > 0 for that h whatever the run's; ``None`` (or ``"none"``, as a TOML
            file and ``--gain hold_period=none`` give it) for the plain law.
            :attr:`hold_period` is the h in use (None: plain), and a run's
            ``Result.settings["hold_period"]`` records it.
        joint_dynamics: see :class:`~nftsmc_pin.controllers.base.Controller`.
    """

    KERNEL = KERNEL
    #: Its default gains, the same on every robot: the error dynamics ë + kd ė + kp e = 0
    #: (ωn = 10 rad/s, ζ = 1) do not depend on the robot's inertia.
    FIXED_GAINS: ClassVar[dict] = {"kp": 100.0, "kd": 20.0}
    key = "computed_torque"
    name = "ComputedTorque"
    sliding_unit = "rad/s"

    def __init__(self, model: pin.Model, kp=DEFAULT, kd=DEFAULT, *, torque_limit=None,
                 hold_period=RUN_PERIOD, joint_dynamics=True):
        super().__init__(model, torque_limit=torque_limit, joint_dynamics=joint_dynamics)
        kp, kd = self._chosen(kp=kp, kd=kd)
        kp, kd = self._gain("kp", kp), self._gain("kd", kd)
        self._require("kp", kp, kp >= 0, "kp >= 0")
        self._require("kd", kd, kd >= 0, "kd >= 0")
        self.gains = {"kp": kp, "kd": kd}
        self._gains = np.ascontiguousarray(np.vstack([kp, kd, np.zeros(self.nv)]))
        self._hold_choice = _hold_choice(hold_period)
        if self._hold_choice != RUN_PERIOD:
            self._hold_for(self._hold_choice)

    @property
    def hold_period(self) -> float | None:
        """The hold period h [s] the law compensates (None: the plain law)."""
        return float(self._gains[2, 0]) if self._hold else None

    def use_period(self, dt: float) -> None:
        """Compensate a hold of ``dt`` [s] if ``hold_period`` was ``"dt"`` (runs call it)."""
        if self._hold_choice == RUN_PERIOD:
            self._hold_for(float(dt))

    def _hold_for(self, h: float | None) -> None:
        self._gains[2] = 0.0 if h is None else h
        self._hold = h is not None

    def torque_state(self, q, v, out) -> tuple:
        """(q_m, v_m), the state predicted half a period ahead: the kernel's rows of ``out``.

        (q, v) itself for the plain law. ``out`` is the kernel's rows (one state or a batch);
        on manifold joints q_m = q ⊕ δq.
        """
        if not self._hold:
            return q, v
        if self._vector_space:
            return out[QM], out[VM]
        return pin.integrate(self.model, q, out[DQ]), out[VM]

    @staticmethod
    def sliding_surface(gains: dict, e, ed) -> tuple:
        """(f(e), g(ė)) of :func:`surface` (the gains do not enter it)."""
        return surface(e, ed)

    def surface_rate(self, e: np.ndarray) -> np.ndarray:
        """ė*(e) = −(k_p / k_d) e [rad/s], the PD loop's first-order part (0 where k_d = 0).

        The URDF's joint dynamics are fed forward at v_ref + ė* (``joint_dynamics``).
        """
        kp, kd = self.gains["kp"], self.gains["kd"]
        ratio = np.divide(kp, kd, out=np.zeros_like(kp), where=kd > 0)
        return -ratio * e

    def _terms(self, e, ed):
        return [("the term kp e", self.gains["kp"] * e, ("kp",)),
                ("the term kd ė", self.gains["kd"] * ed, ("kd",))]


def _hold_choice(value):
    """``hold_period`` checked: ``"dt"``, None (or ``"none"``), or a finite number > 0 [s]."""
    if isinstance(value, str) and value.lower() == "none":  # (TOML has no null)
        return None
    if value is None or (isinstance(value, str) and value == RUN_PERIOD):
        return value
    try:
        return positive_number("ComputedTorque", "hold_period", value, "s")
    except InvalidInputError:
        raise InvalidInputError(
            f"ComputedTorque: hold_period must be {RUN_PERIOD!r} (the run's control period), "
            f"None or 'none' (the plain law) or a finite number > 0 [s]; got "
            f"{repr(value)[:80]}") from None
