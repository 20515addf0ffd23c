r"""The physics of a MuJoCo model that the controller's Pinocchio model has not.

Pinocchio's model of a robot is its rigid-body dynamics, M(q) v̇ + C(q, v) v + G(q) = τ,
with the file's viscous damping and Coulomb friction beside it (``model.damping``,
``model.friction``). An MJCF file may give MuJoCo more: joint springs, dry friction as a
constraint, gravity compensation, fluid forces, equality constraints, tendons, actuators'
own forces. :class:`~.plant.MujocoPlant` turns each off (:func:`turn_off`), as it turns
off contacts and joint-limit stops, unless ``keep`` names it (:data:`KEEPABLE`); a kept
element is said in one :class:`~nftsmc_pin.exceptions.ModelWarning` line, since the runs
then differ from the controller's model. :func:`check_rigid` then measures, at random
states, every generalised force MuJoCo computes besides the rigid-body ones and refuses
the robot if one is left that Pinocchio's model does not predict, naming MuJoCo's field:
an element added to MuJoCo after this module was written is caught there.

The file's ``<option>`` gravity and its ``<flag>`` switches that remove physics both
models have (``gravity``, ``damper``, ``spring``, ``frictionloss``) apply to both models:
Pinocchio's MJCF parser reads neither, so :func:`file_options` writes them into the
Pinocchio model (gravity, damping and friction zeroed as the file says).
"""

from __future__ import annotations

import copy
import warnings
from collections.abc import Iterable

import numpy as np
import pinocchio as pin

from ..exceptions import InvalidInputError, ModelWarning, UnsupportedModelError

#: What ``MujocoPlant(keep=...)`` may keep, with the words of its warning.
KEEPABLE = {
    "stiffness": "joint springs (stiffness, springref, springdamper)",
    "frictionloss": "MuJoCo's frictionloss constraint instead of the smooth Coulomb torque",
    "gravcomp": "gravity compensation (body gravcomp)",
    "fluid": "fluid forces (option density, viscosity, wind)",
    "equality": "equality constraints",
    "tendons": "tendon springs and damping",
}

#: MuJoCo's generalised forces [N m or N] besides the rigid-body ones, in dof order; what
#: :func:`check_rigid` expects of each: the Pinocchio model's damping −b v, or zero.
FORCES = ("qfrc_spring", "qfrc_damper", "qfrc_gravcomp", "qfrc_fluid", "qfrc_passive",
          "qfrc_actuator", "qfrc_constraint")

#: Relative size of a left-over force or acceleration that :func:`check_rigid` refuses.
_TOLERANCE = 1e-8


def keep_names(keep) -> tuple[str, ...]:
    """``keep`` (a name, or names, of :data:`KEEPABLE`) as a sorted tuple.

    Raises:
        InvalidInputError: a name not in :data:`KEEPABLE`, or not a string.
    """
    names = [keep] if isinstance(keep, str) else keep
    if not isinstance(names, Iterable) or not all(isinstance(n, str) for n in names):
        raise InvalidInputError(f"MujocoPlant: keep must be names among {list(KEEPABLE)}; "
                                f"got {keep!r}")
    names = tuple(sorted(set(names)))
    unknown = [n for n in names if n not in KEEPABLE]
    if unknown:
        raise InvalidInputError(f"MujocoPlant: keep names {unknown} unknown; it may keep "
                                f"{list(KEEPABLE)}")
    return names


def present(m) -> tuple[str, ...]:
    """The names of :data:`KEEPABLE` whose element the compiled model ``m`` has."""
    found = {
        "stiffness": m.jnt_stiffness.any() or m.jnt_stiffnesspoly.any(),
        "frictionloss": m.dof_frictionloss.any() or m.tendon_frictionloss.any(),
        "gravcomp": m.body_gravcomp.any(),
        "fluid": m.opt.density != 0 or m.opt.viscosity != 0,
        "equality": m.neq > 0 and m.eq_active0.any(),
        "tendons": m.ntendon > 0 and (m.tendon_stiffness.any() or m.tendon_stiffnesspoly.any()
                                      or m.tendon_damping.any() or m.tendon_dampingpoly.any()),
    }
    return tuple(name for name in KEEPABLE if found[name])


def file_options(mujoco, m, model: pin.Model) -> pin.Model:
    """Apply the file's gravity and physics-removing ``<flag>`` switches to both models.

    Returns the Pinocchio model (a copy if anything changed): its gravity is MuJoCo's
    ``opt.gravity`` (zero with the ``gravity`` flag disabled) [m/s²]; with ``damper``
    disabled its damping, with ``frictionloss`` disabled its friction are zero, as in
    MuJoCo. MuJoCo's ``spring`` and ``damper`` flags are then cleared (the springs zeroed
    instead): with both set MuJoCo skips the passive-force callback that applies the
    run's disturbances and friction.
    """
    bits = mujoco.mjtDisableBit
    flags = int(m.opt.disableflags)
    gravity = np.zeros(3) if flags & int(bits.mjDSBL_GRAVITY) else np.array(m.opt.gravity)
    changes = {"gravity": not np.array_equal(gravity, model.gravity.linear),
               "damping": bool(flags & int(bits.mjDSBL_DAMPER)),
               "friction": bool(flags & int(bits.mjDSBL_FRICTIONLOSS))}
    if any(changes.values()):
        model = model.copy()
        model.gravity.linear = gravity
    if changes["damping"]:
        model.damping[:] = 0.0
        m.dof_damping[:] = m.dof_dampingpoly[:] = 0.0
        m.tendon_damping[:] = m.tendon_dampingpoly[:] = 0.0
    if changes["friction"]:
        model.friction[:] = 0.0
        m.dof_frictionloss[:] = m.tendon_frictionloss[:] = 0.0
    if flags & int(bits.mjDSBL_SPRING):
        m.jnt_stiffness[:] = m.jnt_stiffnesspoly[:] = 0.0
        m.tendon_stiffness[:] = m.tendon_stiffnesspoly[:] = 0.0
    m.opt.disableflags = flags & ~int(bits.mjDSBL_SPRING) & ~int(bits.mjDSBL_DAMPER)
    return model


def turn_off(mujoco, m, keep: tuple[str, ...], damping: np.ndarray | None,
             dofs: np.ndarray) -> None:
    """Turn off in ``m`` what Pinocchio's model has not, but the elements ``keep`` names.

    ``damping``: MuJoCo's joint damping b for the run [N m s/rad] (Pinocchio's
    ``model.damping``, or zeros), written at ``dofs``; None keeps the file's (springs kept:
    a ``springdamper`` adds its damping to the joint's). Always off: actuators' own damping
    and armature (MuJoCo applies them with the actuators disabled), nonlinear
    damping (``dof_dampingpoly``), tendon armature, sleeping bodies, and MuJoCo options
    that change how the damping is integrated (``eulerdamp``) or the state reset
    (``autoreset``) the run relies on.
    """
    bits = mujoco.mjtDisableBit
    if "stiffness" not in keep:
        m.jnt_stiffness[:] = m.jnt_stiffnesspoly[:] = 0.0
    if damping is not None:
        m.dof_damping[dofs] = damping
    m.dof_dampingpoly[:] = 0.0
    if "frictionloss" not in keep:
        m.dof_frictionloss[:] = m.tendon_frictionloss[:] = 0.0
    if "gravcomp" not in keep:
        m.body_gravcomp[:] = 0.0
    else:  # as a passive force: the actuators' route (actuatorgravcomp) is disabled with them
        m.jnt_actgravcomp[:] = 0
    if "fluid" not in keep:
        m.opt.density, m.opt.viscosity, m.opt.wind = 0.0, 0.0, np.zeros(3)
    flags = int(m.opt.disableflags) & ~int(bits.mjDSBL_EULERDAMP) & ~int(bits.mjDSBL_AUTORESET)
    flags = (flags & ~int(bits.mjDSBL_EQUALITY) if "equality" in keep
             else flags | int(bits.mjDSBL_EQUALITY))
    m.opt.disableflags = flags
    if "tendons" not in keep:
        m.tendon_stiffness[:] = m.tendon_stiffnesspoly[:] = 0.0
        m.tendon_damping[:] = m.tendon_dampingpoly[:] = 0.0
        m.tendon_frictionloss[:] = 0.0
    m.tendon_armature[:] = 0.0
    m.actuator_damping[:] = m.actuator_dampingpoly[:] = m.actuator_armature[:] = 0.0
    m.opt.enableflags = int(m.opt.enableflags) & ~int(mujoco.mjtEnableBit.mjENBL_SLEEP)


def warn_kept(path, kept: Iterable[str]) -> None:
    """One :class:`ModelWarning` line naming the kept elements (none: nothing said)."""
    kept = list(kept)
    if kept:
        warnings.warn(f"{path}: the MuJoCo plant keeps {'; '.join(KEEPABLE[n] for n in kept)} "
                      f"(keep={kept}), which the controller's model does not include: runs "
                      "differ from its dynamics", ModelWarning, stacklevel=3)


def check_rigid(plant, mujoco) -> None:
    """Refuse a robot on which MuJoCo applies a force the Pinocchio model does not predict.

    On a copy of the plant's MuJoCo model with the kept elements turned off too, and the
    contacts and limits off (they act only at a contact or a limit), at three seeded
    random states (q, v) with no applied torque: each of MuJoCo's :data:`FORCES` must be
    what Pinocchio's model predicts (−b v for ``qfrc_damper`` and ``qfrc_passive``, with
    the run's damping b; zero for the others), and the whole force behind MuJoCo's
    acceleration, M(q) q̈ (MuJoCo's M: a kept point-mass floor is the mass check's
    business), must be Pinocchio's −C(q, v) v − G(q) − b v, within 1e-8 relative [N m].

    Raises:
        UnsupportedModelError: naming the first field that differs, its size and the state.
    """
    m = copy.copy(plant.mj_model)
    damping = np.array(plant.model.damping) if plant.damping else np.zeros(plant.nv)
    turn_off(mujoco, m, (), damping, plant.mj_dofs)
    bits = mujoco.mjtDisableBit
    m.opt.disableflags = int(m.opt.disableflags) | int(bits.mjDSBL_CONTACT) | \
        int(bits.mjDSBL_LIMIT)
    d, data = mujoco.MjData(m), plant.model.createData()
    generator = np.random.default_rng(1)
    for _ in range(3):
        q = pin.integrate(plant.model, pin.neutral(plant.model),
                          generator.uniform(-1, 1, plant.nv))
        v = generator.uniform(-1, 1, plant.nv)
        plant.to_mujoco(d, q, v)
        mujoco.mj_forward(m, d)
        expected = -damping * v
        gaps = {name: np.abs(getattr(d, name)[plant.mj_dofs]
                             - (expected if name in ("qfrc_damper", "qfrc_passive") else 0.0))
                for name in FORCES}
        total = np.zeros(m.nv)  # the whole generalised force MuJoCo's qacc answers
        mujoco.mj_mulM(m, d, total, d.qacc)
        rigid = expected - pin.rnea(plant.model, data, q, v, np.zeros(plant.nv))
        gaps["M qacc"] = np.abs(total[plant.mj_dofs] - rigid)
        scale = max(1.0, np.abs(rigid).max())
        for name, gap in gaps.items():
            if not gap.max() <= _TOLERANCE * scale:
                joint = plant.model.names[1 + int(np.argmax(gap))]
                raise UnsupportedModelError(
                    f"{plant.path}: MuJoCo's {name} is {gap.max():.3g} off what the Pinocchio "
                    f"model predicts (joint {joint!r}, at q = {np.round(q, 4).tolist()}): the "
                    "file has physics the controller's model lacks and the plant cannot turn "
                    "off; remove that element from the file")
