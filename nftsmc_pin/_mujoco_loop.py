"""The closed loop of :func:`nftsmc_pin.simulate.simulate` with MuJoCo as the plant.

The same loop as the Pinocchio plant's: at each control instant t_k = k dt the controller
reads the (optionally noisy) state, in Pinocchio's coordinates, and its torque τ_k, clipped
at the actuator limits, is held over [t_k, t_k + dt) as MuJoCo's ``qfrc_applied``. MuJoCo
advances ``substeps`` steps of h = dt / substeps with its integrator (RK4 by default).

External torques and friction enter through MuJoCo's passive-force callback, evaluated in
every stage of the integrator, so that they act as in our RK4: τ_ext at the stage times
t, t + h/2, t + h/2 and t + h⁻ (the left limit, as :func:`disturbance_grid`), friction
−b v − F_c tanh(v / v_s) at the stage velocity. The callback is process-wide in MuJoCo:
runs that need it hold a lock alone (runs without it share it), so concurrent threads take
turns with a hooked run (processes do not); it acts
on its own run's data only and passes any other to the callback it replaced.
"""

from __future__ import annotations

import copy
import threading
from collections.abc import Callable

import numpy as np

from ._validation import as_vector, effort_limits, jsonable
from .exceptions import InvalidInputError, NumericalError
from .mujoco_plant import URDF_FRICTION_SMOOTHING, MujocoPlant, import_mujoco


class _HookLock:
    """The lock around MuJoCo's passive-force hook, which is one per process.

    A run that sets the hook holds the lock alone; runs that step without it share the
    lock, so that no run steps while another sets or clears the hook (MuJoCo then finds a
    hook half-removed: "py_mjcb_passive is null"). Runs without the hook still run side by
    side.
    """

    def __init__(self):
        self._condition = threading.Condition()
        self._sharing = 0  # runs stepping without the hook
        self._alone = False  # a run that set the hook

    def acquire(self, alone: bool) -> None:
        with self._condition:
            if alone:
                self._condition.wait_for(lambda: not self._alone and self._sharing == 0)
                self._alone = True
            else:
                self._condition.wait_for(lambda: not self._alone)
                self._sharing += 1

    def release(self, alone: bool) -> None:
        with self._condition:
            if alone:
                self._alone = False
            else:
                self._sharing -= 1
            self._condition.notify_all()


_HOOK_LOCK = _HookLock()


def mujoco_steps(plant: MujocoPlant, dt: float, substeps: int) -> tuple[int, float]:
    """MuJoCo steps per control period and their length h [s].

    dt / substeps, or the plant's own ``timestep`` when it has one (dt must then be a whole
    number of them, and ``substeps`` 1 or that number).

    Raises:
        InvalidInputError: dt is not a whole number of the plant's timesteps.
    """
    if plant.timestep is None:
        return substeps, dt / substeps
    count = round(dt / plant.timestep)
    if count < 1 or abs(count * plant.timestep - dt) > 1e-9 * dt or substeps not in (1, count):
        raise InvalidInputError(
            f"dt = {dt:g} s must be a whole number of the MuJoCo plant's timestep "
            f"({plant.timestep:g} s), and substeps 1 or dt / timestep; got substeps = {substeps}")
    return count, plant.timestep


def simulate_mujoco(
    plant: MujocoPlant,
    controller,
    reference,
    q0,
    v0,
    duration: float,
    dt: float,
    *,
    substeps: int = 1,
    disturbance=None,
    friction=None,
    noise=None,
    actuator_limit=None,
    velocity_bound: float = 1e4,
    progress: Callable[[int, int], None] | None = None,
):
    """:func:`nftsmc_pin.simulate.simulate` on a :class:`MujocoPlant` (same arguments).

    Returns:
        The :class:`~nftsmc_pin.simulate.Result`, in Pinocchio's coordinates; its settings
        add ``plant_engine = "mujoco"`` and ``mujoco`` (integrator, step, contacts, limits).

    Raises:
        InvalidInputError: bad arguments.
        SimulationDivergedError: a non-finite state, the velocity bound exceeded, a
            controller failure, or MuJoCo's own instability warning (it resets the state).
    """
    from .controllers.base import Controller, _kernels
    from .simulate import (
        _check_grid,
        _CheckedController,
        _PassiveController,
        _result,
        _sampled,
        check_models,
        disturbance_grid,
        diverged_error,
        friction_rows,
        warn_if_undersampled,
    )

    mujoco = import_mujoco()
    steps = _check_grid(duration, dt, substeps)
    n_sub, h = mujoco_steps(plant, dt, substeps)
    model = plant.model
    nq, nv = model.nq, model.nv
    warn_if_undersampled(controller, dt)
    if controller is None:
        controller = _PassiveController(nv)
    elif not isinstance(controller, Controller):
        controller = _CheckedController(controller, nv)
    check_models(model, getattr(controller, "inner", controller))
    q = as_vector("q0", q0, nq).copy()
    v = as_vector("v0", v0, nv).copy()
    t = np.arange(steps) * dt
    if reference is None:
        q_ref, v_ref, a_ref = np.tile(q, (steps, 1)), np.zeros((steps, nv)), np.zeros((steps, nv))
    else:
        q_ref, v_ref, a_ref = _sampled(reference, model, t)  # shapes and finiteness checked
    rows = friction_rows(friction, nv)
    viscous, coulomb, smoothing = rows
    urdf_coulomb = plant.coulomb
    noise_q, noise_v = noise.draw(steps, nv) if noise is not None else (None, None)
    limit = effort_limits("simulate", "actuator_limit", model, actuator_limit)
    floor = None if limit is None else -limit
    vector_space = nq == nv

    m = copy.copy(plant.mj_model)  # this run's step; the plant's model is left as it is
    m.opt.timestep = h
    d = mujoco.MjData(m)
    d.time = 0.0
    plant.to_mujoco(d, q, v)
    dofs = plant.mj_dofs
    # Views into MjData's memory (stable for its life); in MuJoCo's own order.
    qpos, qvel, applied, passive_force = d.qpos, d.qvel, d.qfrc_applied, d.qfrc_passive
    same_order = plant.same_order
    if same_order:  # the state is MuJoCo's own arrays: nothing to copy or convert
        q, v = qpos, qvel
    ext = (disturbance_grid(disturbance, 0, steps * n_sub, h, nv) if disturbance is not None
           else None)
    friction_on = bool(viscous.any() or coulomb.any() or urdf_coulomb.any())
    needs_callback = ext is not None or friction_on
    offsets = (0, 1, 1, 2) if plant.integrator == "RK4" else (0,)
    last = len(offsets) - 1
    stage = [0, 0]  # the disturbance row of this step, the stage within it
    previous = None  # the hook this run replaces, read under the lock
    has_coulomb, has_urdf_coulomb = bool(coulomb.any()), bool(urdf_coulomb.any())

    def passive(model_, data_):  # the hook is process-wide: act on this run's data only
        if data_ is not d:
            if previous is not None:
                previous(model_, data_)
            return
        index = stage[1]
        stage[1] = index + 1
        if friction_on:
            velocity = qvel if same_order else qvel[dofs]  # read only: no copy needed
            force = -viscous * velocity
            if has_coulomb:
                force -= coulomb * np.tanh(velocity / smoothing)
            if has_urdf_coulomb:
                force -= urdf_coulomb * np.tanh(velocity / URDF_FRICTION_SMOOTHING)
            if ext is not None:
                force += ext[stage[0] + offsets[index if index < last else last]]
        else:
            force = ext[stage[0] + offsets[index if index < last else last]]
        if same_order:
            np.add(passive_force, force, out=passive_force)
        else:
            passive_force[dofs] += force

    log = np.zeros((steps, nq + 3 * nv))
    s_row = (controller._out[_kernels().S] if isinstance(controller, Controller)
             else np.zeros(nv))
    compute, integrate = controller.compute, None
    if not vector_space:
        import pinocchio as pin

        integrate = pin.integrate
    report_every = max(1, steps // 100)
    counters = {name: int(getattr(controller, name)) for name in ("calls", "guard_hits")
                if hasattr(controller, name)}
    settings_of = _settings_maker(plant, controller, dt, substeps, n_sub, h, duration, steps,
                                  disturbance, friction, noise, limit, q0, v0)

    def diverged(k, message, joint=None):
        partial = _result(model, log, t, q_ref, v_ref, k, q, v, settings_of())
        return diverged_error(model, k, dt, message, q, v, joint, partial)

    step, absolute = mujoco.mj_step, np.abs
    _HOOK_LOCK.acquire(alone=needs_callback)
    if needs_callback:
        previous = mujoco.get_mjcb_passive()
        mujoco.set_mjcb_passive(passive)
    tau_columns, s_columns = slice(nq + nv, nq + 2 * nv), slice(nq + 2 * nv, None)
    try:
        for k in range(steps):
            row = log[k]
            row[:nq] = q
            row[nq:nq + nv] = v
            if noise_q is None:
                q_meas, v_meas = q, v
            else:
                q_meas = q + noise_q[k] if vector_space else integrate(model, q, noise_q[k])
                v_meas = v + noise_v[k]
            try:
                tau = compute(q_meas, v_meas, q_ref[k], v_ref[k], a_ref[k])
            except NumericalError as exc:
                raise diverged(k, f"the controller failed: {exc}") from exc
            if limit is not None:
                tau = np.maximum(np.minimum(tau, limit), floor)
            row[tau_columns] = tau
            row[s_columns] = s_row
            if same_order:
                applied[:] = tau
            else:
                applied[dofs] = tau
            for sub in range(n_sub):
                stage[0], stage[1] = 3 * (k * n_sub + sub), 0
                step(m, d)
            # Once per period. MuJoCo checks every step and, on a non-finite or huge
            # position, velocity or acceleration, warns and resets the data (time to 0):
            if d.time < (k + 0.5) * dt:  # the state shown is the one MuJoCo refused, at t_k
                q, v = row[:nq].copy(), row[nq:nq + nv].copy()
                raise diverged(k, "MuJoCo reported an unstable simulation (a bad position, "
                               "velocity or acceleration from this state) and reset its state")
            if not same_order:  # (else q, v are MuJoCo's own arrays, already up to date)
                q, v = plant.from_mujoco(d, q)
            if not absolute(v).max() <= velocity_bound:  # NaN fails too
                bad = np.flatnonzero(~(absolute(v) <= velocity_bound))
                raise diverged(k + 1, "state not finite or beyond the velocity bound "
                               f"({velocity_bound:g} rad/s)", joint=int(bad[0]))
            if progress is not None and k % report_every == 0:
                progress(k, steps)
    finally:
        if needs_callback:
            mujoco.set_mjcb_passive(previous)
        _HOOK_LOCK.release(alone=needs_callback)
    if progress is not None:
        progress(steps, steps)
    return _result(model, log, t, q_ref, v_ref, steps, q.copy(), v.copy(), settings_of(),
                   controller, counters)


def _settings_maker(plant, controller, dt, substeps, n_sub, h, duration, steps, disturbance,
                    friction, noise, limit, q0, v0):
    model = plant.model

    def settings():
        mujoco_settings = plant.settings()
        mujoco_settings.update(step=h, steps_per_period=n_sub)
        return jsonable({
            "controller": getattr(controller, "name", type(controller).__name__),
            "gains": getattr(controller, "gains", {}),
            "dt": dt, "substeps": substeps, "duration": duration, "steps": steps,
            "plant": model.name, "nq": model.nq, "nv": model.nv,
            "disturbance": repr(disturbance), "friction": repr(friction), "noise": repr(noise),
            "actuator_limit": limit,
            "q0": as_vector("q0", q0, model.nq), "v0": as_vector("v0", v0, model.nv),
            "plant_engine": "mujoco", "mujoco": mujoco_settings,
            "contacts": plant.contacts, "joint_limits": plant.joint_limits,
        })

    return settings

