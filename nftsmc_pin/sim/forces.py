"""What acts on the plant besides the controller: external torques and joint friction.

* :func:`disturbance_grid`: an :class:`~nftsmc_pin.sim.disturbance.ExternalTorque` sampled at
  the RK4 stage times, so that every loop applies it at the same instants;
* :func:`plant_friction_rows`: the friction a plant applies, the run's
  :class:`~nftsmc_pin.sim.disturbance.Friction` and the URDF's joint dynamics summed into one
  law, τ_f = −b v − F_c tanh(v / v_s), with one smoothing v_s.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from ..checks import flag, per_joint
from ..exceptions import InvalidInputError
from ..model.dynamics import JOINT_FRICTION_SMOOTHING as _JOINT_FRICTION_SMOOTHING
from .disturbance import ExternalTorque, Friction


def disturbance_grid(disturbance: ExternalTorque, first: int, stop: int, h: float,
                     nv: int) -> np.ndarray:
    """τ_ext at the RK4 stage times of the integrator steps ``first`` to ``stop - 1`` (length h).

    Three rows per step g: τ_ext(g h), τ_ext(g h + h/2) and the left limit τ_ext((g+1) h⁻),
    so that a torque that jumps on a step boundary acts from that boundary on.
    """
    g = np.arange(first, stop)
    grid = np.empty((3 * len(g), nv))
    for rows, method, times in ((slice(0, None, 3), "torque", g * h),
                                (slice(1, None, 3), "torque", g * h + h / 2),
                                (slice(2, None, 3), "torque_left", (g + 1) * h)):
        try:
            values = np.asarray(getattr(disturbance, method)(times, nv))
        except NotImplementedError:
            raise InvalidInputError(f"disturbance {type(disturbance).__name__} must implement "
                                    f"{method}(t, nv) (subclass ExternalTorque and define "
                                    "torque)") from None
        if values.shape != (len(g), nv) or values.dtype.kind not in "iuf":
            raise InvalidInputError(f"disturbance {type(disturbance).__name__}.{method}(t, nv) "
                                    f"must return {len(g)} rows of nv = {nv} real numbers; got "
                                    f"shape {values.shape}, dtype {values.dtype}")
        grid[rows] = values
    if not np.isfinite(grid).all():
        k = int(np.argwhere(~np.isfinite(grid))[0][0])
        t_bad = (first + k // 3) * h + (k % 3) * h / 2
        raise InvalidInputError(f"disturbance {disturbance!r} is not finite at t = {t_bad:g} s: "
                                f"{grid[k].tolist()}")
    return grid


def friction_rows(friction: Friction | None, nv: int) -> np.ndarray:
    """(3, nv): viscous b, Coulomb F_c and smoothing v_s of ``friction`` (none: 0, 0, 1).

    Raises:
        InvalidInputError: negative coefficients, a non-positive smoothing, wrong sizes.
    """
    rows = np.zeros((3, nv))
    rows[2] = 1.0
    if friction is None:
        return rows
    rows[0] = per_joint("friction", "viscous", friction.viscous, nv)
    rows[1] = per_joint("friction", "coulomb", friction.coulomb, nv)
    rows[2] = per_joint("friction", "smoothing", friction.smoothing, nv)
    for row, name, ok in ((0, "viscous", rows[0] >= 0), (1, "coulomb", rows[1] >= 0),
                          (2, "smoothing", rows[2] > 0)):
        if not ok.all():
            constraint = "> 0" if name == "smoothing" else ">= 0"
            raise InvalidInputError(f"friction {name} must be {constraint}; got "
                                    f"{rows[row].tolist()}")
    return rows


#: The velocity scale v_s [rad/s] of the URDF's Coulomb friction when no Friction gives one
#: (the model layer's, which the laws' compensation uses too).
JOINT_FRICTION_SMOOTHING = _JOINT_FRICTION_SMOOTHING


def plant_friction_rows(plant: pin.Model, friction: Friction | None,
                        joint_dynamics: bool = True) -> np.ndarray:
    r"""(3, nv): the plant's viscous b, Coulomb F_c and smoothing v_s, all sources summed.

    With ``joint_dynamics`` the URDF's joint dynamics of the plant are added to
    ``friction``'s coefficients, joint by joint:

    .. math::

        b = b_\text{friction} + \text{model.damping}, \qquad
        F_c = F_{c,\text{friction}} + \text{model.friction},

    so τ_f = −b v − F_c tanh(v / v_s), with ``friction``'s smoothing v_s, or
    :data:`JOINT_FRICTION_SMOOTHING` (1e-3 rad/s) without a ``friction``. A run with
    ``joint_dynamics=True`` is therefore the same run as one with ``joint_dynamics=False``
    and ``Friction(viscous=b, coulomb=F_c, smoothing=v_s)``.

    Raises:
        InvalidInputError: as :func:`friction_rows`, or a plant whose damping or friction
            is negative or not finite.
    """
    flag("", "joint_dynamics", joint_dynamics)
    if not joint_dynamics:
        return friction_rows(friction, plant.nv)
    return combined_friction_rows(friction, plant.nv, *joint_dynamics_of(plant))


def combined_friction_rows(friction: Friction | None, nv: int, damping: np.ndarray,
                           coulomb: np.ndarray) -> np.ndarray:
    """(3, nv): ``friction``'s rows plus joint dynamics ``damping`` and ``coulomb``, one law.

    The one smoothing is ``friction``'s, or :data:`JOINT_FRICTION_SMOOTHING` without one
    (see :func:`plant_friction_rows`). What every plant applies: ours all of it, MuJoCo's
    the viscous part of the joint dynamics in its own joints and the rest through its hook.
    """
    rows = friction_rows(friction, nv)
    if friction is None:
        rows[2] = JOINT_FRICTION_SMOOTHING
    rows[0] += damping
    rows[1] += coulomb
    return rows


def joint_dynamics_of(plant: pin.Model) -> tuple[np.ndarray, np.ndarray]:
    """The plant's URDF viscous damping [N m s/rad] and Coulomb friction [N m], per dof.

    Raises:
        InvalidInputError: a negative or non-finite coefficient (a model edited by hand).
    """
    damping = np.array(plant.damping, dtype=float)
    coulomb = np.array(plant.friction, dtype=float)
    for name, values in (("damping", damping), ("friction", coulomb)):
        if values.shape != (plant.nv,) or not (np.isfinite(values).all() and (values >= 0).all()):
            raise InvalidInputError(f"the plant's model.{name} must be {plant.nv} finite values "
                                    f">= 0 (the URDF's joint dynamics); got {values.tolist()}")
    return damping, coulomb
