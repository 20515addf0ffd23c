r"""A MuJoCo plant: the robot simulated by MuJoCo, controlled through its Pinocchio model.

:class:`MujocoPlant` compiles a URDF (or reads an MJCF file) into a MuJoCo model and builds
the Pinocchio model of the same robot (:attr:`MujocoPlant.model`) for the controllers.
:func:`nftsmc_pin.sim.loop.simulate` accepts the plant wherever it accepts a Pinocchio
model: it is an *engine plant* of the run core (:mod:`nftsmc_pin.sim.setup`), whose
:meth:`MujocoPlant.run` is the loop (:func:`nftsmc_pin.mujoco.loop.run_mujoco`) and
:meth:`MujocoPlant.joint_dynamics` its share of the friction.

Joints are matched by name. A revolute or prismatic joint has the same coordinate on both
sides; a continuous joint is one angle θ in MuJoCo and the pair (cos θ, sin θ) in
Pinocchio. Velocities are the joint rates on both sides, in Pinocchio's order.

The physics MuJoCo adds to the rigid-body dynamics is off unless asked for: contacts
(``contacts``), joint-limit stops (``joint_limits``), actuator models (the torque is
applied as a generalised force, ``qfrc_applied``; MJCF actuators are disabled), and the
MJCF physics the Pinocchio model has not (springs, MuJoCo's frictionloss constraint,
gravity compensation, fluid forces, equality constraints, tendons: :mod:`.physics`),
each kept on request (``keep``) with one warning line. A force MuJoCo would still apply
that the Pinocchio model does not predict is refused when the plant is built. Armature
is whatever the file says (Pinocchio's MJCF parser reads it too; a URDF has none); the
file's gravity is given to the Pinocchio model. With ``damping=True`` the URDF's
``<dynamics damping>`` is MuJoCo's joint damping, τ = −b v, and its ``friction`` a smooth
Coulomb torque −F_c tanh(v / v_s) applied through ``qfrc_passive`` in every integrator
stage with the run's friction, one law with one smoothing v_s as on our plant (the run's
:class:`~nftsmc_pin.sim.disturbance.Friction`'s, else 1e-3 rad/s); MuJoCo's own
``frictionloss`` is a constraint, which our plant has not. With ``damping=False`` both are
zero.

The mujoco package is an optional dependency (``pip install nftsmc-pin[mujoco]``): this
module imports it only when a plant is built.
"""

from __future__ import annotations

import copy
import os
from collections.abc import Callable, Iterable, Mapping
from pathlib import Path

import numpy as np
import pinocchio as pin

from ..checks import ROBOT_FILE_LIMIT, flag, positive_number, read_text
from ..exceptions import (
    InvalidInputError,
    UnsupportedModelError,
    URDFNotFoundError,
    URDFParseError,
)
from ..model.cache import cached
from ..model.dynamics import mass_matrix
from .extra import import_mujoco
from .loop import run_mujoco
from .physics import check_rigid, file_options, keep_names, present, turn_off, warn_kept

#: MuJoCo's integrators by the names :class:`MujocoPlant` accepts.
INTEGRATORS = ("RK4", "Euler", "implicit", "implicitfast")

#: Relative agreement of Pinocchio's and MuJoCo's mass matrix and bias forces required
#: when a plant is built (they agree to about 1e-14 on consistent models).
_AGREEMENT = 1e-8


class MujocoPlant:
    """A robot simulated by MuJoCo, from a URDF or an MJCF file.

    Args:
        path: a URDF (root ``<robot>``) or an MJCF file (root ``<mujoco>``).
        lock_joints: joints held fixed in both models, as in
            :func:`nftsmc_pin.model.load_model` (names, or ``{name: value}``); URDF only.
        contacts: keep the collision geometry and let MuJoCo compute contacts.
        joint_limits: enforce the file's joint ranges as MuJoCo limit constraints.
        damping: apply the URDF's ``<dynamics damping friction>`` (MJCF: the file's
            ``damping``; its ``frictionloss`` only with this on); False zeroes them.
        timestep: MuJoCo's step [s]; by default dt / substeps of each simulation (with
            substeps automatic by default: stable for the damping MuJoCo integrates
            explicitly, :attr:`implicit_damping`). When given, a simulation's dt must be a
            whole number of steps, and a step too long for the damping is warned about.
        integrator: MuJoCo's integrator, one of :data:`INTEGRATORS`.
        point_mass_inertia: how a body with zero rotational inertia (a point mass, like
            the paper's arm) is made valid for MuJoCo, whose compiler refuses it. None
            (default): compiled with a 1e-12 kg m² floor, then the URDF's exact inertia is
            written back into the compiled model (the dynamics stay exact; only MuJoCo's
            contact-softness constants keep the floor). A number: a floor [kg m²] on every
            principal moment (MuJoCo's ``boundinertia``), kept.
        edit: called as ``edit(spec)`` with the ``mujoco.MjSpec`` before compiling, to add
            what the robot file has not (a table, a light); it must not move or add joints.
        keep: MJCF physics the Pinocchio model has not, kept on request (names of
            :data:`.physics.KEEPABLE`: ``"stiffness"``, ``"frictionloss"``, ``"gravcomp"``,
            ``"fluid"``, ``"equality"``, ``"tendons"``); off by default, as contacts and
            limits are. A kept element the file has is said in one
            :class:`~nftsmc_pin.exceptions.ModelWarning` line.

    Attributes:
        model: the Pinocchio model of the same robot, for the controllers.
        mj_model: the compiled ``mujoco.MjModel``.
        path: the robot file.

    Raises:
        MissingExtraError: the mujoco package is not installed.
        URDFNotFoundError, URDFParseError, URDFModelError: as :func:`load_model` (an
            MJCF file too: not a regular file, too large, or not UTF-8 text).
        UnsupportedModelError: a joint MuJoCo and Pinocchio do not share, a MuJoCo
            compile error, or models that disagree (mass matrix or bias forces), or a
            force MuJoCo applies that the Pinocchio model does not predict
            (:func:`.physics.check_rigid`, naming MuJoCo's field).
        InvalidInputError: a bad option.
    """

    #: The engine's name in results (``plant_engine``).
    engine = "mujoco"
    #: How to run without the damping that limits the step (a divergence's message).
    without_damping = ("MujocoPlant(..., damping=False), or an integrator that damps "
                       "implicitly (integrator='implicitfast')")

    def __init__(
        self,
        path: str | os.PathLike,
        *,
        lock_joints: Iterable[str] | Mapping[str, float] = (),
        contacts: bool = False,
        joint_limits: bool = False,
        damping: bool = True,
        timestep: float | None = None,
        integrator: str = "RK4",
        point_mass_inertia: float | None = None,
        edit: Callable | None = None,
        keep: Iterable[str] = (),
    ):
        mujoco = import_mujoco()
        for name, value in (("contacts", contacts), ("joint_limits", joint_limits),
                            ("damping", damping)):
            flag("MujocoPlant", name, value)
        if integrator not in INTEGRATORS:
            raise InvalidInputError(f"MujocoPlant: integrator must be one of {INTEGRATORS}; "
                                    f"got {integrator!r}")
        if timestep is not None:  # None: dt / substeps of each run
            timestep = positive_number("MujocoPlant", "timestep", timestep, "s")
        if point_mass_inertia is not None and not (  # True is no inertia floor
                isinstance(point_mass_inertia, int | float)
                and not isinstance(point_mass_inertia, bool)
                and point_mass_inertia > 1e-15 and np.isfinite(point_mass_inertia)):
            raise InvalidInputError("MujocoPlant: point_mass_inertia must be None or a number "
                                    f"> 1e-15 [kg m^2]; got {point_mass_inertia!r}")
        self.keep = keep_names(keep)
        self.path = Path(path)
        self.contacts, self.joint_limits, self.damping = bool(contacts), bool(joint_limits), \
            bool(damping)
        self.timestep = timestep
        self.integrator = integrator
        self.point_mass_inertia = point_mass_inertia
        self.lock_joints = (dict(lock_joints) if isinstance(lock_joints, Mapping)
                            else [lock_joints] if isinstance(lock_joints, str)  # one joint
                            else list(lock_joints))
        self.format, spec = self._read(mujoco, edit)
        try:
            self.mj_model = spec.compile()
        except Exception as exc:  # mujoco raises ValueError with the compiler's message
            raise UnsupportedModelError(f"{self.path}: MuJoCo cannot compile the robot: "
                                        f"{exc}") from exc
        self._map_joints(mujoco)
        self._configure(mujoco)
        self._check_agreement(mujoco)
        check_rigid(self, mujoco)
        warn_kept(self.path, [name for name in self.keep if name in self.file_physics])

    # ----------------------------------------------------------------- building

    def _read(self, mujoco, edit):
        from ..model.loader import load_model, load_unlocked, lock_configuration

        # A regular UTF-8 file of bounded size: MuJoCo would read a Latin-1 file and fail
        # later, on its first name (UnicodeDecodeError).
        text = read_text(self.path, "robot", limit=ROBOT_FILE_LIMIT, error=URDFNotFoundError,
                         decode_error=URDFParseError)
        if _root_tag(text, self.path) == "mujoco":
            if self.lock_joints:
                raise UnsupportedModelError(
                    f"{self.path}: lock_joints is supported for URDF robots; in an MJCF file "
                    "remove the joint (the body is then welded to its parent)")
            self.model = _pinocchio_from_mjcf(self.path)
            spec = mujoco.MjSpec.from_file(str(self.path))
            fmt = "mjcf"
        else:
            from .urdf import POINT_MASS_FLOOR, locked_values, mujoco_urdf

            self.model = load_model(self.path, lock_joints=self.lock_joints)
            locked = {}
            if self.lock_joints:
                # the full model as load_model locks it (mimic joints not refused before
                # locking, which is how they are dealt with)
                full, description = load_unlocked(self.path)
                joint_ids, q_lock = lock_configuration(full, self.lock_joints, description)
                locked = locked_values(full, q_lock, joint_ids)
            floor = (POINT_MASS_FLOOR if self.point_mass_inertia is None
                     else self.point_mass_inertia)
            xml = mujoco_urdf(text, self.path, locked=locked, contacts=self.contacts,
                              inertia_floor=floor)
            try:
                spec = mujoco.MjSpec.from_string(xml)
            except Exception as exc:
                raise UnsupportedModelError(f"{self.path}: MuJoCo cannot read the URDF: "
                                            f"{exc}") from exc
            fmt = "urdf"
        if edit is not None:
            edit(spec)
        return fmt, spec

    def _map_joints(self, mujoco) -> None:
        """Index arrays between Pinocchio's joints and MuJoCo's, matched by name."""
        m, model = self.mj_model, self.model
        hinge, slide = int(mujoco.mjtJoint.mjJNT_HINGE), int(mujoco.mjtJoint.mjJNT_SLIDE)
        qpos, dofs, continuous, bodies = [], [], [], []
        for joint_id in range(1, model.njoints):
            name, joint = model.names[joint_id], model.joints[joint_id]
            mj_joint = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, name)
            if mj_joint < 0:
                raise UnsupportedModelError(f"{self.path}: joint {name!r} of the Pinocchio model "
                                            "has no MuJoCo joint of that name")
            kind = int(m.jnt_type[mj_joint])
            if joint.nv != 1 or kind not in (hinge, slide):
                raise UnsupportedModelError(
                    f"{self.path}: joint {name!r} ({joint.shortname()}) is not a revolute, "
                    "continuous or prismatic joint; the MuJoCo plant supports those only")
            qpos.append(int(m.jnt_qposadr[mj_joint]))
            dofs.append(int(m.jnt_dofadr[mj_joint]))
            continuous.append(joint.nq == 2)
            bodies.append(int(m.jnt_bodyid[mj_joint]))
        if m.nv != model.nv:
            raise UnsupportedModelError(
                f"{self.path}: MuJoCo has {m.nv} degrees of freedom, Pinocchio {model.nv} "
                "(a free or ball joint, or a joint Pinocchio does not see)")
        self.mj_qpos = np.array(qpos, dtype=np.intp)
        self.mj_dofs = np.array(dofs, dtype=np.intp)
        self.continuous = np.array(continuous, dtype=bool)
        self.mj_bodies = np.array(bodies, dtype=np.intp)
        idx_q = [model.joints[j].idx_q for j in range(1, model.njoints)]
        self._idx_q = np.array(idx_q, dtype=np.intp)
        self._plain = ~self.continuous
        # Pinocchio's q indices of the plain joints and of the continuous joints' cosines,
        # worked out once: from_mujoco runs every control period.
        self._plain_q, self._cos_q = self._idx_q[self._plain], self._idx_q[self.continuous]
        #: Pinocchio's q and v are MuJoCo's qpos and qvel as they are (same joints, order).
        self.same_order = bool(
            not self.continuous.any() and m.nq == model.nq
            and np.array_equal(self.mj_qpos, np.arange(m.nq))
            and np.array_equal(self.mj_dofs, np.arange(m.nv))
            and np.array_equal(self._idx_q, np.arange(model.nq)))

    def _configure(self, mujoco) -> None:
        """Options: integrator, disabled constraint kinds and actuators, damping, inertias.

        The file's gravity and physics switches first (:func:`.physics.file_options`,
        into both models), then what the Pinocchio model has not is turned off but what
        ``keep`` names (:func:`.physics.turn_off`).
        """
        m = self.mj_model
        opt = m.opt
        opt.integrator = {"RK4": mujoco.mjtIntegrator.mjINT_RK4,
                          "Euler": mujoco.mjtIntegrator.mjINT_EULER,
                          "implicit": mujoco.mjtIntegrator.mjINT_IMPLICIT,
                          "implicitfast": mujoco.mjtIntegrator.mjINT_IMPLICITFAST}[self.integrator]
        self.model = file_options(mujoco, m, self.model)
        #: The elements of :data:`.physics.KEEPABLE` the file has (kept or turned off).
        self.file_physics = present(m)
        bits = mujoco.mjtDisableBit
        # what the options ask for acts even if the file disables it (or all constraints)
        flags = (int(opt.disableflags) | int(bits.mjDSBL_ACTUATION)) & ~int(
            bits.mjDSBL_CONSTRAINT)
        for on, bit in ((self.contacts, bits.mjDSBL_CONTACT),
                        (self.joint_limits, bits.mjDSBL_LIMIT)):
            flags = flags & ~int(bit) if on else flags | int(bit)
        opt.disableflags = flags
        if self.timestep is not None:
            opt.timestep = self.timestep
        # The smooth Coulomb friction our plant applies, instead of MuJoCo's constraint.
        self.coulomb = np.zeros(self.model.nv)
        if self.damping and "frictionloss" not in self.keep:
            self.coulomb[:] = m.dof_frictionloss[self.mj_dofs]
        damping = (None if self.damping and "stiffness" in self.keep  # + a springdamper's
                   else np.array(self.model.damping) if self.damping else np.zeros(self.nv))
        turn_off(mujoco, m, self.keep, damping, self.mj_dofs)
        if not self.damping:
            m.dof_damping[:] = 0.0
        if self.format == "urdf" and self.point_mass_inertia is None:
            self._restore_point_masses(mujoco)

    def _restore_point_masses(self, mujoco) -> None:
        """Write back the URDF's inertia of the bodies MuJoCo's compiler had to floor.

        A body with a principal moment at the floor gets Pinocchio's inertia of the same
        body (the URDF's, fixed links merged as MuJoCo merged them): zero for a point mass.
        """
        from .urdf import POINT_MASS_FLOOR

        m = self.mj_model
        floored = [(joint_id, body) for joint_id, body in enumerate(self.mj_bodies, start=1)
                   if (m.body_inertia[body] <= POINT_MASS_FLOOR * (1 + 1e-9)).any()]
        if floored:
            self._check_frames(mujoco)
        for joint_id, body in floored:
            _write_inertia(m, body, self.model.inertias[joint_id])

    def _check_agreement(self, mujoco) -> None:
        """Refuse models whose M(q) or bias forces C v + G disagree between the engines."""
        generator = np.random.default_rng(0)
        data, mj_data = self.model.createData(), mujoco.MjData(self.mj_model)
        for _ in range(3):
            q = pin.randomConfiguration(self.model, -np.ones(self.model.nq),
                                        np.ones(self.model.nq))
            q[np.isnan(q)] = 0.0
            q = pin.normalize(self.model, q)
            v = generator.uniform(-1, 1, self.model.nv)
            mass, bias = self.mass_and_bias(mujoco, mj_data, q, v)
            pin_mass = mass_matrix(self.model, data, q)
            pin_bias = pin.rnea(self.model, data, q, v, np.zeros(self.model.nv))
            scale = max(1.0, np.abs(pin_mass).max(), np.abs(pin_bias).max())
            gap = max(np.abs(mass - pin_mass).max(), np.abs(bias - pin_bias).max())
            # A point-mass floor kept in MuJoCo adds up to that much per body to M.
            floor = 3.0 * len(self.mj_bodies) * (self.point_mass_inertia or 0.0)
            if not gap <= _AGREEMENT * scale + floor:
                raise UnsupportedModelError(
                    f"{self.path}: MuJoCo's and Pinocchio's dynamics of this robot differ by "
                    f"{gap:.3g} (mass matrix or bias forces, at q = {q.tolist()}); a joint "
                    "axis, frame, inertia or armature is read differently by the two engines")

    # ----------------------------------------------------------------- runs

    def run(self, setup):
        """Run ``setup`` (a :class:`~nftsmc_pin.sim.setup.RunSetup`) with MuJoCo stepping."""
        return run_mujoco(self, setup)

    def joint_dynamics(self, requested: bool | None):
        """(on, damping, Coulomb friction, applied natively) of this plant for a run.

        The URDF's joint dynamics are compiled into the plant (``damping``): a run asking
        for them (``requested``) must agree, None takes the plant's. The viscous damping
        is MuJoCo's own joint damping (applied natively); the Coulomb friction the run's
        hook applies, in Pinocchio's dof order.

        Raises:
            InvalidInputError: ``requested`` disagrees with the plant's ``damping``.
        """
        if requested is not None and bool(requested) != self.damping:
            raise InvalidInputError(
                f"simulate: joint_dynamics={requested!r} disagrees with this MuJoCo plant, "
                f"built with damping={self.damping}: a MuJoCo plant's joint dynamics are "
                f"compiled into it; build MujocoPlant(..., damping={bool(requested)})")
        damping = np.array(self.mj_model.dof_damping[self.mj_dofs], dtype=float)
        return self.damping, damping, self.coulomb.copy(), True

    @property
    def implicit_damping(self) -> bool:
        """Whether MuJoCo integrates the joint damping implicitly (any integrator but RK4).

        MuJoCo's Euler integrator treats joint damping implicitly, and ``implicit`` and
        ``implicitfast`` all velocity-dependent forces; its RK4 is explicit, as ours, so a
        strongly damped light joint needs several steps per control period there too
        (:mod:`nftsmc_pin.sim.stability`). The Coulomb friction and a run's
        :class:`~nftsmc_pin.sim.disturbance.Friction` go through the passive-force hook:
        explicit with every integrator.
        """
        return self.integrator != "RK4"

    # ----------------------------------------------------------------- state maps

    @property
    def nq(self) -> int:
        """Pinocchio's configuration size."""
        return self.model.nq

    @property
    def nv(self) -> int:
        """The degrees of freedom."""
        return self.model.nv

    @property
    def name(self) -> str:
        """The robot's name."""
        return self.model.name

    def to_mujoco(self, data, q, v) -> None:
        """Write Pinocchio's (q, v) into the ``mujoco.MjData`` ``data``."""
        joint_q = np.empty(len(self._idx_q))
        joint_q[self._plain] = q[self._plain_q]
        starts = self._cos_q
        joint_q[self.continuous] = np.arctan2(q[starts + 1], q[starts])
        data.qpos[self.mj_qpos] = joint_q
        data.qvel[self.mj_dofs] = v

    def from_mujoco(self, data, q: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
        """Pinocchio's (q, v) from the ``mujoco.MjData`` ``data`` (q written into ``q``)."""
        q = np.empty(self.model.nq) if q is None else q
        joint_q = data.qpos[self.mj_qpos]
        q[self._plain_q] = joint_q[self._plain]
        starts = self._cos_q
        angles = joint_q[self.continuous]
        q[starts], q[starts + 1] = np.cos(angles), np.sin(angles)
        return q, data.qvel[self.mj_dofs].copy()

    def mass_and_bias(self, mujoco, data, q, v) -> tuple[np.ndarray, np.ndarray]:
        """MuJoCo's mass matrix (``mj_fullM``) and bias forces (``qfrc_bias``) at (q, v).

        In Pinocchio's joint order; the bias is C(q, v) v + G(q) [N m].
        """
        self.to_mujoco(data, q, v)
        mujoco.mj_forward(self.mj_model, data)
        full = np.zeros((self.mj_model.nv, self.mj_model.nv))
        mujoco.mj_fullM(self.mj_model, data, full)
        dofs = self.mj_dofs
        return full[np.ix_(dofs, dofs)], data.qfrc_bias[dofs].copy()

    # ----------------------------------------------------------------- variants

    def with_inertias(self, model: pin.Model) -> MujocoPlant:
        """A copy whose bodies have the inertias of ``model`` (a perturbed :attr:`model`).

        For plants of :mod:`nftsmc_pin.model.perturb` (``scale_inertias``, ``add_payload``): each
        Pinocchio body (the link of a joint with the fixed links merged into it) is the
        MuJoCo body of that joint, with the same frame, so its mass, centre of mass and
        rotational inertia are written into the MuJoCo model (principal axes by an
        eigendecomposition, as MuJoCo's compiler does).

        Raises:
            InvalidInputError: ``model`` is not the same robot (sizes, joint names).
            UnsupportedModelError: a MuJoCo body does not have the joint's frame.
        """
        mujoco = import_mujoco()
        if (model.nq, model.nv, list(model.names)) != (self.model.nq, self.model.nv,
                                                       list(self.model.names)):
            raise InvalidInputError("with_inertias: the model is not this plant's robot "
                                    f"(joints {list(model.names)[1:]})")
        self._check_frames(mujoco)
        plant = copy.copy(self)
        plant.mj_model = copy.copy(self.mj_model)
        plant.model = model
        for joint_id, body in enumerate(self.mj_bodies, start=1):
            _write_inertia(plant.mj_model, body, model.inertias[joint_id])
        plant._check_agreement(mujoco)
        return plant

    def _check_frames(self, mujoco) -> None:
        """Check that each joint's MuJoCo body has Pinocchio's joint frame (at a random q).

        Once it has passed, a plant (and the copies :meth:`with_inertias` makes, whose
        kinematics are the same) does not check again: a study calls it for every run.
        """
        if getattr(self, "_frames_checked", False):
            return
        q = pin.normalize(self.model, pin.randomConfiguration(
            self.model, -np.ones(self.model.nq), np.ones(self.model.nq)))
        data, mj_data = self.model.createData(), mujoco.MjData(self.mj_model)
        pin.forwardKinematics(self.model, data, q)
        self.to_mujoco(mj_data, q, np.zeros(self.model.nv))
        mujoco.mj_kinematics(self.mj_model, mj_data)
        for joint_id, body in enumerate(self.mj_bodies, start=1):
            placement = data.oMi[joint_id]
            gap = max(np.abs(placement.translation - mj_data.xpos[body]).max(),
                      np.abs(placement.rotation - mj_data.xmat[body].reshape(3, 3)).max())
            if gap > 1e-9:
                raise UnsupportedModelError(
                    f"{self.path}: the MuJoCo body of joint {self.model.names[joint_id]!r} is "
                    f"not at its Pinocchio frame (gap {gap:.3g}); its inertia cannot be mapped")
        self._frames_checked = True

    def settings(self) -> dict:
        """What the Result records about this plant (JSON-able)."""
        mujoco = import_mujoco()
        return {"engine": "mujoco", "mujoco_version": mujoco.__version__,
                "file": str(self.path), "format": self.format,
                "integrator": self.integrator, "contacts": self.contacts,
                "joint_limits": self.joint_limits, "damping": self.damping,
                "timestep": self.timestep, "point_mass_inertia": self.point_mass_inertia,
                "lock_joints": self.lock_joints, "keep": list(self.keep),
                "turned_off": [n for n in self.file_physics if n not in self.keep]}

    def __repr__(self) -> str:
        return (f"MujocoPlant({str(self.path)!r}, contacts={self.contacts}, "
                f"joint_limits={self.joint_limits}, damping={self.damping}, "
                f"integrator={self.integrator!r}"
                + (f", keep={list(self.keep)!r})" if self.keep else ")"))


def _write_inertia(m, body: int, inertia: pin.Inertia) -> None:
    """Set MuJoCo body ``body``'s mass, centre of mass and inertia from Pinocchio's.

    The rotational inertia about the centre of mass is split into principal moments and
    axes (an eigendecomposition, as MuJoCo's compiler does), the axes as ``body_iquat``.
    """
    moments, axes = np.linalg.eigh(inertia.inertia)
    if np.linalg.det(axes) < 0:
        axes[:, 0] = -axes[:, 0]
    quat = pin.Quaternion(axes)
    m.body_mass[body] = inertia.mass
    m.body_ipos[body] = inertia.lever
    m.body_inertia[body] = np.maximum(moments, 0.0)
    m.body_iquat[body] = (quat.w, quat.x, quat.y, quat.z)
    # MuJoCo skips the inertial frame's placement where the compiler found it equal to the
    # body's (body_sameframe): it may not be any more.
    m.body_sameframe[body] = 0  # mjSAMEFRAME_NONE


def _root_tag(text: str, path: Path) -> str:
    """The root element's name of an XML file (DTDs and entities refused, as for URDF)."""
    from xml.parsers import expat

    from ..exceptions import URDFParseError

    def refuse(*_args):
        raise URDFParseError(f"{path}: XML document type declarations and entities are not "
                             "allowed in a robot file")

    root: list[str] = []

    def start(name, _attributes):
        if not root:
            root.append(name)

    parser = expat.ParserCreate()
    parser.StartDoctypeDeclHandler = parser.EntityDeclHandler = refuse
    parser.ExternalEntityRefHandler = refuse
    parser.StartElementHandler = start
    try:
        parser.Parse(text, True)
    except expat.ExpatError as exc:
        raise URDFParseError(f"{path}: malformed XML at line {exc.lineno}: "
                             f"{expat.ErrorString(exc.code)}") from exc
    if not root or root[0] not in ("robot", "mujoco"):
        raise URDFParseError(f"{path}: the root element is <{root[0] if root else ''}>; a "
                             "robot file is a URDF (<robot>) or an MJCF file (<mujoco>)")
    return root[0]


def _pinocchio_from_mjcf(path: Path) -> pin.Model:
    """Pinocchio's model of an MJCF robot (its MJCF parser), as a fixed-base manipulator."""
    from ..model.loader import _check_fixed_base

    try:
        model = pin.buildModelFromMJCF(str(path))
    except Exception as exc:
        raise UnsupportedModelError(f"{path}: Pinocchio cannot read the MJCF file: "
                                    f"{exc}") from exc
    _check_fixed_base(model, path)
    if model.nv == 0:
        raise UnsupportedModelError(f"{path}: the MJCF robot has no joint")
    return model


#: Options a scenario's ``[mujoco]`` table may set (the keywords of :class:`MujocoPlant`).
SCENARIO_OPTIONS = ("contacts", "joint_limits", "damping", "timestep", "integrator",
                    "point_mass_inertia", "keep")

def cached_plant(path: str | os.PathLike, lock_joints=(), options: Mapping | None = None,
                 ) -> MujocoPlant:
    """A :class:`MujocoPlant` of ``path`` built once per process for the same options.

    What a study's worker uses: each process compiles its own MuJoCo model on its first run
    and reuses it (the simulation copies the compiled model, so runs do not share state).
    The file's content is part of the key (:func:`nftsmc_pin.model.cache.cached`).

    Raises:
        InvalidInputError: an option outside :data:`SCENARIO_OPTIONS`.
    """
    options = dict(options or {})
    unknown = sorted(set(options) - set(SCENARIO_OPTIONS))
    if unknown:
        raise InvalidInputError(f"unknown [mujoco] option(s) {unknown}; known: "
                                f"{list(SCENARIO_OPTIONS)}")
    locks = (tuple(sorted((k, repr(v)) for k, v in lock_joints.items()))
             if isinstance(lock_joints, Mapping)
             else (lock_joints,) if isinstance(lock_joints, str) else tuple(lock_joints))
    key = (locks, tuple(sorted((k, repr(v)) for k, v in options.items())))
    return cached("mujoco", path, key,
                  lambda: MujocoPlant(path, lock_joints=lock_joints, **options))
