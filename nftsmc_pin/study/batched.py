"""Many runs on one plant advanced together: the ``batched`` engine's simulator.

B runs that share the controller (law and gains), the reference, dt and duration, but not
their initial state, disturbance, friction or noise, are advanced in lock step: per
control period one compiled law for all runs
(:func:`~nftsmc_pin.controllers._kernels.control_batch`) and one ``pin.rneaInParallel``
for their torques on the nominal model; per RK4 stage one ``pin.abaInParallel`` (OpenMP
threads over the runs, from a ``pin.ModelPool``) when the runs share their plant, or one
``pin.aba`` per run when each has its own (``plants``: the same joints, other inertias,
as sampled payloads and mass scales give), and one compiled kernel. It is the single-run
simulator's arithmetic, run by run, so each Result equals
:func:`nftsmc_pin.simulate.simulate`'s.

Memory: a batch logs (B, N, nq + 3 nv) floats; disturbances and noise are generated in
chunks of time, so they add little.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from .. import integrator
from .._validation import as_vector, effort_limits, jsonable, per_joint
from ..controllers.base import Controller, _kernels
from ..exceptions import InvalidInputError, SimulationDivergedError
from ..simulate import (
    Result,
    _check_grid,
    check_models,
    disturbance_grid,
    diverged_error,
    plant_friction_rows,
    warn_if_undersampled,
)
from .engines import default_workers

_CHUNK = 1000  # control periods per chunk of generated disturbance and noise


def simulate_batch(plant: pin.Model, controller: Controller, reference, q0, v0,
                   duration: float, dt: float, *, substeps: int = 1, disturbances=None,
                   frictions=None, noises=None, actuator_limit=None,
                   velocity_bound: float = 1e4, threads: int | None = None,
                   plants=None, joint_dynamics: bool = True) -> list:
    """Simulate B runs at once; element b is run b's Result, or its SimulationDivergedError.

    Args:
        plant: the shared plant; vector-space joints only (nq = nv).
        controller: one of the library's controllers, on the nominal model.
        reference: the shared reference, or None (each run holds its q0).
        q0: (B, nq) initial configurations.
        v0: (B, nv) initial velocities.
        duration: simulated time [s].
        dt: control period [s].
        substeps: RK4 steps per control period.
        disturbances: per-run external torques (a list with None entries), or None.
        frictions: per-run :class:`~nftsmc_pin.disturbance.Friction`, or None.
        noises: per-run :class:`~nftsmc_pin.disturbance.MeasurementNoise`, or None.
        actuator_limit: as in :func:`~nftsmc_pin.simulate.simulate`.
        velocity_bound: as in :func:`~nftsmc_pin.simulate.simulate`.
        threads: OpenMP threads of the parallel dynamics (default: the usable cores).
        plants: per-run plants (B models with ``plant``'s joints, e.g. other inertias), or
            None: every run on ``plant``.
        joint_dynamics: as in :func:`~nftsmc_pin.simulate.simulate` (the URDF's damping and
            Coulomb friction, on by default).
    """
    if plant.nq != plant.nv:
        raise InvalidInputError("the batched engine supports vector-space models (nq = nv) "
                                "only; use the serial or processes engine")
    if not isinstance(controller, Controller):
        raise InvalidInputError("the batched engine runs the library's controllers only")
    check_models(plant, controller)
    steps = _check_grid(duration, dt, substeps)
    warn_if_undersampled(controller, dt)
    nv = plant.nv
    q0 = np.array([as_vector(f"q0[{b}]", x, nv) for b, x in enumerate(np.atleast_2d(q0))])
    v0 = np.array([as_vector(f"v0[{b}]", x, nv) for b, x in enumerate(np.atleast_2d(v0))])
    batch = len(q0)
    if v0.shape != q0.shape:
        raise InvalidInputError(f"q0 and v0 must have the same number of runs; got "
                                f"{len(q0)} and {len(v0)}")
    disturbances = list(disturbances or [None] * batch)
    frictions = list(frictions or [None] * batch)
    noises = list(noises or [None] * batch)
    threads = threads or default_workers()
    kernels = _kernels()
    t = np.arange(steps) * dt
    h = dt / substeps
    if reference is None:
        q_ref = v_ref = a_ref = None
        zeros = np.zeros((batch, nv))
    else:
        q_ref, v_ref, a_ref = (np.ascontiguousarray(x) for x in reference.sample(plant, t))
    limit = effort_limits("simulate_batch", "actuator_limit", plant, actuator_limit)

    work = np.zeros((integrator.WORK_ROWS, batch, nv))
    work[integrator.Q], work[integrator.V] = q0, v0
    for b, friction in enumerate(frictions):
        rows = plant_friction_rows(plant, friction, joint_dynamics)
        work[integrator.VISCOUS, b], work[integrator.COULOMB, b] = rows[0], rows[1]
        work[integrator.SMOOTHING, b] = rows[2]
    q, v = work[integrator.Q], work[integrator.V]
    qs, vs, taus = work[integrator.QS], work[integrator.VS], work[integrator.TAUS]
    out = np.zeros((kernels.N_ROWS, batch, nv))  # run b's controller diagnostics: out[:, b]
    s_rows, a_cmd = out[kernels.S], out[kernels.A_CMD]
    codes = np.zeros(batch, dtype=np.int64)
    bad = np.full(batch, -1, dtype=np.int64)
    alive = np.ones(batch, dtype=np.bool_)
    guard_hits = np.zeros(batch, dtype=np.int64)
    log = np.zeros((steps, batch, 4 * nv))  # q | v | tau | s per run, as the single-run log
    tau, acc = np.zeros((batch, nv)), np.zeros((batch, nv))
    aba_all = _aba_of_all(plant, plants, batch, threads, qs, vs, taus, acc)
    nominal_pool = pin.ModelPool(controller.model, threads)  # the controller's RNEA
    failures: dict[int, SimulationDivergedError] = {}
    streams = [None if n is None else n.streams() for n in noises]
    q_std = np.array([per_joint("noise", "q_std", 0.0 if n is None else n.q_std, nv)
                      for n in noises])
    v_std = np.array([per_joint("noise", "v_std", 0.0 if n is None else n.v_std, nv)
                      for n in noises])
    has_noise = any(s is not None for s in streams)
    has_ext = any(d is not None for d in disturbances)
    stride = 1 if has_ext else 0
    ext = np.zeros((batch, 1, nv))
    law, gains = controller._LAW, controller._gains
    torque_limit = controller._torque_limit

    for start in range(0, steps, _CHUNK):
        stop = min(steps, start + _CHUNK)
        if has_ext:
            ext = np.zeros((batch, 3 * (stop - start) * substeps, nv))
            for b, disturbance in enumerate(disturbances):
                if disturbance is not None:
                    ext[b] = disturbance_grid(disturbance, start * substeps, stop * substeps,
                                              h, nv)
        if has_noise:
            noise_q = np.zeros((batch, stop - start, nv))
            noise_v = np.zeros((batch, stop - start, nv))
            for b, pair in enumerate(streams):
                if pair is not None:
                    noise_q[b] = pair[0].standard_normal((stop - start, nv)) * q_std[b]
                    noise_v[b] = pair[1].standard_normal((stop - start, nv)) * v_std[b]
        for k in range(start, stop):
            if has_noise:
                q_meas, v_meas = q + noise_q[:, k - start], v + noise_v[:, k - start]
            else:
                q_meas, v_meas = q, v
            if q_ref is None:
                refs = (q0, zeros, zeros)
            else:
                refs = (q_ref[k:k + 1], v_ref[k:k + 1], a_ref[k:k + 1])
            if kernels.control_batch(law, q_meas, refs[0], v_meas, refs[1], refs[2], gains, out,
                                     codes, alive, guard_hits):
                for b in np.flatnonzero(alive & (codes < 0)):
                    failures[b] = diverged_error(plant, k, dt, "the controller overflowed or "
                                                 "saw a non-finite state", q[b], v[b])
                    alive[b] = False
                    q[b], v[b] = q0[b], 0.0  # a harmless state for the parallel calls
            pin.rneaInParallel(threads, nominal_pool, q_meas.T, v_meas.T, a_cmd.T, tau.T)
            for bound in (torque_limit, limit):  # the controller's, then the actuators'
                if bound is not None:
                    np.minimum(tau, bound, out=tau)
                    np.maximum(tau, -bound, out=tau)
            for sub in range(substeps):
                row = 3 * ((k - start) * substeps + sub) * stride
                integrator.rk4_begin_batch(work, tau, s_rows, log, k if sub == 0 else -1, ext,
                                           row, alive)
                for index, offset in ((0, 1), (1, 1), (2, 2)):
                    aba_all()
                    integrator.rk4_stage_batch(index, h, work, acc, ext, row + offset * stride,
                                               alive)
                aba_all()
                if not integrator.rk4_finish_batch(h, work, acc, alive, velocity_bound, bad):
                    continue
                for b in np.flatnonzero(alive & (bad >= 0)):
                    failures[b] = diverged_error(plant, k + 1, dt, "state not finite or beyond "
                                                 f"the velocity bound ({velocity_bound:g} "
                                                 "rad/s)", q[b], v[b], int(bad[b]))
                    alive[b] = False
                    q[b], v[b] = q0[b], 0.0  # a harmless state for the parallel calls

    settings = {"controller": controller.name, "gains": jsonable(controller.gains), "dt": dt,
                "substeps": substeps, "duration": duration, "steps": steps,
                "plant": plant.name, "nq": nv, "nv": nv, "engine": "batched"}
    results = []
    for b in range(batch):
        if b in failures:
            results.append(failures[b])
            continue
        q_log, v_log, tau_log, s_log = (np.ascontiguousarray(log[:, b, i * nv:(i + 1) * nv])
                                        for i in range(4))
        run_q_ref = np.tile(q0[b], (steps, 1)) if q_ref is None else q_ref
        run_v_ref = np.zeros((steps, nv)) if q_ref is None else v_ref
        results.append(Result(
            t=t, q=q_log, v=v_log, tau=tau_log, q_ref=run_q_ref, v_ref=run_v_ref,
            e=q_log - run_q_ref, s=s_log, q_final=q[b].copy(), v_final=v[b].copy(),
            settings={**settings, "q0": q0[b].tolist(), "v0": v0[b].tolist(),
                      "calls": steps, "guard_hits": int(guard_hits[b])}))
    return results


def _aba_of_all(plant, plants, batch, threads, qs, vs, taus, acc):
    """A call writing every run's ABA (WORLD convention, as the serial simulator) into acc."""
    if plants is None:
        pool = pin.ModelPool(plant, threads)

        def shared() -> None:
            pin.abaInParallel(threads, pool, qs.T, vs.T, taus.T, acc.T)

        return shared
    plants = list(plants)
    if len(plants) != batch:
        raise InvalidInputError(f"plants must hold one model per run ({batch}); got "
                                f"{len(plants)}")
    for b, model in enumerate(plants):
        if (not isinstance(model, pin.Model) or model.nq != plant.nq or model.nv != plant.nv
                or list(model.names) != list(plant.names)):
            raise InvalidInputError(f"plants[{b}] must be a pin.Model with the joints of "
                                    f"plant ({list(plant.names)})")
    # row views made once (the arrays are never reallocated): no indexing in the loop
    runs = [(model, model.createData(), qs[b], vs[b], taus[b], acc[b])
            for b, model in enumerate(plants)]
    aba, world = pin.aba, pin.Convention.WORLD

    def each() -> None:
        for model, data, q, v, tau, out in runs:
            out[:] = aba(model, data, q, v, tau, world)

    return each



