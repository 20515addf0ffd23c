"""The closed loop: a digital controller (zero-order hold) driving an RK4-integrated plant.

At each control instant t_k = k dt the controller reads the (optionally noisy) state and
the reference, and its torque τ_k is held over [t_k, t_k + dt). The plant, a Pinocchio
model that may differ from the controller's nominal one, is integrated by classic RK4
(:mod:`nftsmc_pin.sim.integrator`) with ``substeps`` steps of dt/substeps per control
period, on the manifold (``pin.integrate``), so continuous joints work. The plant's input
is τ_k (clipped at the actuator limits if given) + τ_ext(t) + τ_friction(v). By default
``substeps`` is chosen so that RK4 is stable for the plant's viscous damping
(:mod:`~nftsmc_pin.sim.stability`): one step per period unless a light joint is strongly
damped (the xArm 7: 8 steps at 1 kHz).

By default the plant also has the joint dynamics its URDF declares: Pinocchio reads each
joint's ``<dynamics damping="b" friction="F_c"/>`` into ``model.damping`` and
``model.friction`` (``pin.aba`` does not apply them), and :func:`simulate` adds them to
τ_friction as viscous damping −b v and Coulomb friction −F_c tanh(v / v_s), the same
law as :class:`~nftsmc_pin.sim.disturbance.Friction` (see
:func:`~nftsmc_pin.sim.forces.plant_friction_rows`); ``joint_dynamics=False`` leaves them out.

:func:`simulate` checks its arguments once (:class:`~nftsmc_pin.sim.setup.RunSetup`) and
hands the run to the plant's loop: :func:`run_rk4` here for a Pinocchio model, the plant's
own ``run`` for an engine plant such as :class:`~nftsmc_pin.mujoco.plant.MujocoPlant`.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
import pinocchio as pin

from ..exceptions import NumericalError
from . import integrator
from .disturbance import ExternalTorque, Friction, MeasurementNoise
from .reference import Reference
from .result import Result
from .setup import RunSetup, claimed


def simulate(
    plant,
    controller,
    reference: Reference | None,
    q0,
    v0,
    duration: float,
    dt: float,
    *,
    substeps: int | None = None,
    disturbance: ExternalTorque | None = None,
    friction: Friction | None = None,
    noise: MeasurementNoise | None = None,
    actuator_limit=None,
    velocity_bound: float = 1e4,
    progress: Callable[[int, int], None] | None = None,
    record_every: int = 1,
    joint_dynamics: bool | None = None,
    allow_outside_limits: bool = False,
) -> Result:
    """Run the closed loop for ``duration`` seconds.

    Args:
        plant: the simulated robot (may differ from ``controller.model``): a Pinocchio
            model, or a :class:`~nftsmc_pin.mujoco.plant.MujocoPlant` (MuJoCo steps it).
        controller: any object with ``compute(q, v, q_ref, v_ref, a_ref) -> tau`` (the
            library's controllers, or a law of your own), or None for zero torque (free
            motion).
        reference: the trajectory to track; None holds q0 with zero velocity.
        q0: initial configuration (size nq); on continuous joints each (cos, sin) pair
            must have norm 1 to within 1e-6 (normalised then), else it is refused.
        v0: initial velocity (size nv).
        duration: simulated time [s], a whole number of control periods.
        dt: control period [s] (zero-order hold); Python or NumPy real number.
        substeps: RK4 steps per control period (the integrator step is dt / substeps);
            an integer >= 1 (Python or NumPy), or None (the default): the fewest steps with
            h λ_max <= 2, λ_max the stiffest eigenvalue of M(q)⁻¹ B over the joint-limit box
            (B the plant's viscous damping, :mod:`~nftsmc_pin.sim.stability`), 1 on
            undamped or lightly damped robots. When that is more than one, a
            :class:`~nftsmc_pin.exceptions.DiscretizationWarning` line says so; a given
            number below the stable count (h λ_max >= 2.785) is honoured with a warning
            line. ``settings["substeps"]`` records the count, ``settings["substeps_reason"]``
            ``"automatic"`` or ``"given"``, ``settings["damping_rate"]`` λ_max [1/s].
        disturbance: external torque τ_ext(t) added to the plant's input.
        friction: joint friction of the plant, unknown to the controller (added to the
            URDF's, see ``joint_dynamics``).
        noise: measurement noise on the state the controller sees.
        actuator_limit: None, ``"urdf"`` (the plant's effort limits, 0 meaning unlimited)
            or limits [N m]; the applied torque is clipped to ±limit.
        velocity_bound: a run whose joint speed exceeds this (> 0, ``inf`` for no bound)
            [rad/s] is stopped as diverged.
        progress: called as ``progress(k, N)`` about every 1 % of the run.
        record_every: record every r-th control instant only (t = 0, r dt, 2 r dt, ...),
            an integer >= 1: for long runs, whose full log would not fit in memory. The
            loop itself is unchanged (the controller still acts every dt); only the
            Result is thinner, and :func:`~nftsmc_pin.sim.metrics.metrics` then sums over
            the recorded instants with the spacing r dt (see its docstring).
        joint_dynamics: apply the viscous damping and Coulomb friction the plant's URDF
            declares (``model.damping``, ``model.friction``) on top of ``friction``, as
            :func:`~nftsmc_pin.sim.forces.plant_friction_rows` combines them; False
            simulates the rigid bodies alone (the controllers never know of either). None
            (the default) means True on a Pinocchio model and, on a MuJoCo plant, the
            plant's own ``damping`` option (an explicit value must then agree with it).
        allow_outside_limits: run even if the reference (sampled at every control instant)
            leaves the URDF's position limits or exceeds its velocity limits, or q0 or v0
            does (:mod:`~nftsmc_pin.sim.limits`); by default such a run is refused before
            it starts.

    Returns:
        The recorded :class:`~nftsmc_pin.sim.result.Result`.

    Raises:
        InvalidInputError: bad arguments (sizes, grid, limits, a configuration that is
            not normalised), a reference, q0 or v0 outside the URDF's limits (naming the
            joint, the instant and the value), or a library controller already running in
            another thread.
        InsufficientMemoryError: the log (and the result built from it) would not fit in
            the available memory; the message gives the size and a ``record_every`` that
            fits. Checked before the run starts.
        SimulationDivergedError: the state left the finite range or the velocity bound, or
            the controller overflowed; it carries the time, the joint, the state and the
            partial result. When the step was too long for the plant's damping the message
            names that joint and the two fixes (``substeps``, ``joint_dynamics=False``).
    """
    setup = RunSetup(plant, controller, reference, q0, v0, duration, dt, substeps=substeps,
                     disturbance=disturbance, friction=friction, noise=noise,
                     actuator_limit=actuator_limit, velocity_bound=velocity_bound,
                     progress=progress, record_every=record_every,
                     joint_dynamics=joint_dynamics, allow_outside_limits=allow_outside_limits)
    with claimed(setup.law, setup.dt):
        if setup.engine is not None:
            return setup.plant.run(setup)
        return run_rk4(setup)


class _State:
    """The RK4 loop's arrays: the kernels' work rows, Pinocchio's data, the log."""

    def __init__(self, setup: RunSetup):
        nv = setup.nv
        self.work = work = np.zeros((integrator.WORK_ROWS, nv))
        rows = setup.loop_rows()  # none where the friction is taken implicitly
        work[integrator.VISCOUS], work[integrator.COULOMB], work[integrator.SMOOTHING] = rows
        self.implicit = setup.friction_step()
        self.data = setup.model.createData()
        self.recording = setup.recording()
        self.s_row = setup.sliding_row()
        # The state: on vector-space models q is a row of the work array the kernels update.
        self.v = work[integrator.V]
        self.v[:] = setup.v0
        if setup.vector_space:
            work[integrator.Q] = setup.q0
            self.q = work[integrator.Q]
        else:
            self.q = setup.q0.copy()


def run_rk4(setup: RunSetup) -> Result:
    """Our loop: RK4 on the Pinocchio model ``setup.model``, chunk by chunk."""
    setup.check_memory()
    state = _State(setup)
    h = setup.dt / setup.substeps
    for first, stop in setup.chunks():
        q_ref, v_ref, a_ref = setup.references(first, stop)
        ext = setup.external(first * setup.substeps, stop * setup.substeps, h)
        noise_q, noise_v = setup.noise_draw(stop - first)
        log_rows = state.recording.begin_chunk(first, stop, q_ref, v_ref)
        _advance(setup, state, first, log_rows, q_ref, v_ref, a_ref, ext, noise_q, noise_v)
    return setup.finished(state.recording, state.q, state.v)


def _advance(setup: RunSetup, state: _State, first: int, log_rows, q_ref, v_ref, a_ref, ext,
             noise_q, noise_v) -> None:
    """One chunk of control periods from instant ``first``; the state advances in place.

    Everything the steps use is bound to a local first: per step, one controller call,
    four ABA calls and three compiled kernels per RK4 substep, nothing else.
    """
    plant, data, work, recording = setup.model, state.data, state.work, state.recording
    q, v, s_row, log = state.q, state.v, state.s_row, recording.log
    vector_space, substeps, h = setup.vector_space, setup.substeps, setup.dt / setup.substeps
    stride, ext = (1, ext) if ext is not None else (0, np.zeros((1, setup.nv)))
    vs, dq, taus, qs = (work[r] for r in (integrator.VS, integrator.DQ, integrator.TAUS,
                                          integrator.QS))  # QS: the stage's q (vector spaces)
    compute, aba, integrate = setup.controller.compute, pin.aba, pin.integrate
    # ABA in the WORLD convention, as pin.abaInParallel: the batched engine's runs are then
    # bit for bit the same as these (with LOCAL they differ by rounding, which chaotic
    # chattering, e.g. TSMC's at 1 kHz, amplifies).
    world = pin.Convention.WORLD
    begin, stage, finish = integrator.rk4_begin, integrator.rk4_stage, integrator.rk4_finish
    limit, floor, velocity_bound = setup.limit, setup.floor, setup.velocity_bound
    implicit = state.implicit  # None (RK4), or the implicit-friction step
    progress, report_every, steps = setup.progress, setup.report_every, setup.steps
    substep_range = range(substeps)
    for i, (log_row, q_ref_k, v_ref_k, a_ref_k) in enumerate(
            zip(log_rows, q_ref, v_ref, a_ref, strict=True)):
        if noise_q is None:
            q_meas, v_meas = q, v
        else:
            q_meas = q + noise_q[i] if vector_space else integrate(plant, q, noise_q[i])
            v_meas = v + noise_v[i]
        try:
            tau = compute(q_meas, v_meas, q_ref_k, v_ref_k, a_ref_k)
        except NumericalError as exc:
            raise setup.diverged(first + i, f"the controller failed: {exc}", q, v,
                                 recording) from exc
        if limit is not None:  # a new array: tau may be the controller's own
            tau = np.maximum(np.minimum(tau, limit), floor)
        for sub in substep_range:
            row = 3 * (i * substeps + sub) * stride
            begin(work, q, tau, s_row, log, log_row if sub == 0 else -1, ext, row, vector_space)
            if implicit is not None:  # TAUS = τ + τ_ext: the kernels apply no friction here
                q, failed = implicit(q, v, taus)
                state.q = q
                if failed:
                    raise setup.diverged(first + i + 1, failed, q, v, recording)
                continue
            acc = aba(plant, data, qs if vector_space else q, vs, taus, world)
            stage(0, h, work, acc, ext, row + stride, vector_space)
            acc = aba(plant, data, qs if vector_space else integrate(plant, q, dq), vs, taus,
                      world)
            stage(1, h, work, acc, ext, row + stride, vector_space)
            acc = aba(plant, data, qs if vector_space else integrate(plant, q, dq), vs, taus,
                      world)
            stage(2, h, work, acc, ext, row + 2 * stride, vector_space)
            acc = aba(plant, data, qs if vector_space else integrate(plant, q, dq), vs, taus,
                      world)
            bad = finish(h, work, acc, vector_space, velocity_bound)
            if not vector_space:
                q = state.q = integrate(plant, q, dq)
            if bad >= 0:
                raise setup.diverged(first + i + 1, "state not finite or beyond the velocity "
                                     f"bound ({velocity_bound:g} rad/s)", q, v, recording,
                                     joint=bad)
        if progress is not None and (first + i) % report_every == 0:
            progress(first + i, steps)

