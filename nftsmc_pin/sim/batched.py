"""Many runs on one plant advanced together: the ``batched`` engine's simulator.

B runs that share the controller (law and gains), the reference, dt and duration, but not
their initial state, disturbance, friction or noise, are advanced in lock step: per
control period one compiled law for all runs
(:meth:`~nftsmc_pin.controllers.base.Controller.control_batch`) and one
``pin.rneaInParallel`` for their torques on the nominal model; per RK4 stage one
``pin.abaInParallel`` (OpenMP threads over the runs, from a ``pin.ModelPool``) when the
runs share their plant, or one ``pin.aba`` per run when each has its own (``plants``: the
same joints, other inertias, as sampled payloads and mass scales give), and one compiled
kernel. It is the single-run simulator's arithmetic, run by run, so each Result equals
:func:`nftsmc_pin.sim.loop.simulate`'s, its settings included: every run has its own
:class:`~nftsmc_pin.sim.setup.RunSetup`, which checks its arguments, gives its friction,
disturbance and noise, and assembles its Result.

Memory: a batch logs (B, n_rec, nq + 3 nv) floats (checked before it starts);
disturbances and noise are generated in chunks of time, so they add little.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from ..checks import as_vector
from ..controllers import layout
from ..controllers.base import Controller
from ..exceptions import InvalidInputError, SimulationDivergedError
from ..processes import usable_cpus
from . import integrator
from .setup import Recording, RunSetup, choose_substeps, claimed, warn_if_undersampled

_CHUNK = 1000  # control periods per chunk of generated disturbance and noise


def simulate_batch(plant: pin.Model, controller: Controller, reference, q0, v0,
                   duration: float, dt: float, *, substeps: int | None = None,
                   disturbances=None, frictions=None, noises=None, actuator_limit=None,
                   velocity_bound: float = 1e4, threads: int | None = None,
                   plants=None, joint_dynamics: bool = True, record_every: int = 1,
                   allow_outside_limits: bool = False) -> list:
    """Simulate B runs at once; element b is run b's Result, or its SimulationDivergedError.

    Args:
        plant: the shared plant; vector-space joints only (nq = nv).
        controller: one of the library's controllers, on the nominal model.
        reference: the shared reference, or None (each run holds its q0).
        q0: (B, nq) initial configurations.
        v0: (B, nv) initial velocities.
        duration: simulated time [s].
        dt: control period [s].
        substeps: RK4 steps per control period, or None (the default): each run's
            automatic choice (:func:`~nftsmc_pin.sim.loop.simulate`), the largest of them
            for all (runs on other ``plants`` may need more than one; a run's Result then
            equals ``simulate``'s with that ``substeps``). Warned about once.
        disturbances: per-run external torques (a list with None entries), or None.
        frictions: per-run :class:`~nftsmc_pin.sim.disturbance.Friction`, or None.
        noises: per-run :class:`~nftsmc_pin.sim.disturbance.MeasurementNoise`, or None.
        actuator_limit: as in :func:`~nftsmc_pin.sim.loop.simulate`.
        velocity_bound: as in :func:`~nftsmc_pin.sim.loop.simulate`.
        threads: OpenMP threads of the parallel dynamics (default: the usable cores).
        plants: per-run plants (B models with ``plant``'s joints, e.g. other inertias), or
            None: every run on ``plant``.
        joint_dynamics: as in :func:`~nftsmc_pin.sim.loop.simulate` (the URDF's damping and
            Coulomb friction, on by default).
        record_every: as in :func:`~nftsmc_pin.sim.loop.simulate`.
        allow_outside_limits: as in :func:`~nftsmc_pin.sim.loop.simulate`; the shared
            reference is checked once (against ``plant``'s limits), each q0 and v0 against
            its own.

    Raises:
        InvalidInputError: bad arguments (as :func:`~nftsmc_pin.sim.loop.simulate`'s, run
            by run), a manifold robot, or a controller that is not the library's.
        InsufficientMemoryError: the batch's logs would not fit in memory.
    """
    if not isinstance(plant, pin.Model) or plant.nq != plant.nv:
        raise InvalidInputError("the batched engine supports vector-space models (nq = nv) "
                                "only; use the serial or processes engine")
    if not isinstance(controller, Controller):
        raise InvalidInputError("the batched engine runs the library's controllers only")
    setups = _setups(plant, controller, reference, q0, v0, duration, dt, substeps,
                     disturbances, frictions, noises, actuator_limit, velocity_bound, plants,
                     joint_dynamics, record_every, allow_outside_limits)
    setups[0].check_memory(runs=len(setups))
    with claimed(controller, setups[0].dt):
        return _Batch(setups, plant, plants, controller, threads or usable_cpus()).run()


def _setups(plant, controller, reference, q0, v0, duration, dt, substeps, disturbances,
            frictions, noises, actuator_limit, velocity_bound, plants, joint_dynamics,
            record_every, allow_outside_limits) -> list[RunSetup]:
    """One checked :class:`RunSetup` per run (the warnings said once, one substeps for all)."""
    nv = plant.nv
    q0 = np.array([as_vector(f"q0[{b}]", x, nv) for b, x in enumerate(np.atleast_2d(q0))])
    v0 = np.array([as_vector(f"v0[{b}]", x, nv) for b, x in enumerate(np.atleast_2d(v0))])
    batch = len(q0)
    if v0.shape != q0.shape:
        raise InvalidInputError(f"q0 and v0 must have the same number of runs; got "
                                f"{len(q0)} and {len(v0)}")
    plants = _check_plants(plant, plants, batch)
    per_run = [list(values or [None] * batch) for values in (disturbances, frictions, noises)]
    for name, values in zip(("disturbances", "frictions", "noises"), per_run, strict=True):
        if len(values) != batch:
            raise InvalidInputError(f"{name} must hold one entry per run ({batch}); got "
                                    f"{len(values)}")
    setups = [RunSetup(plants[b] if plants else plant, controller, reference, q0[b], v0[b],
                       duration, dt, substeps=substeps, disturbance=per_run[0][b],
                       friction=per_run[1][b], noise=per_run[2][b],
                       actuator_limit=actuator_limit, velocity_bound=velocity_bound,
                       record_every=record_every, joint_dynamics=joint_dynamics,
                       allow_outside_limits=allow_outside_limits, chunk=_CHUNK,
                       warn_sampling=False, check_reference=b == 0) for b in range(batch)]
    warn_if_undersampled(controller, setups[0].dt, stacklevel=3)  # simulate_batch's caller
    _share_substeps(setups, substeps)
    return setups


def _share_substeps(setups: list[RunSetup], given: int | None) -> None:
    """One substeps for the batch: the given one, or the largest automatic choice."""
    stiffest = max(setups, key=lambda setup: setup.stiffness.rate)
    count, reason = choose_substeps(stiffest.stiffness, stiffest.dt, given, stacklevel=4,
                                    implicit_at=stiffest.implicit_at)  # simulate_batch's caller
    for setup in setups:
        setup.substeps, setup.substeps_reason = count, reason


def _check_plants(plant, plants, batch: int):
    if plants is None:
        return None
    plants = list(plants)
    if len(plants) != batch:
        raise InvalidInputError(f"plants must hold one model per run ({batch}); got "
                                f"{len(plants)}")
    for b, model in enumerate(plants):
        if (not isinstance(model, pin.Model) or model.nq != plant.nq or model.nv != plant.nv
                or list(model.names) != list(plant.names)):
            raise InvalidInputError(f"plants[{b}] must be a pin.Model with the joints of "
                                    f"plant ({list(plant.names)})")
    return plants


class _Batch:
    """The arrays of a batch of runs, and the loop that advances them together."""

    def __init__(self, setups: list[RunSetup], plant, plants, controller, threads: int):
        self.setups, self.controller, self.threads = setups, controller, threads
        first = self.first = setups[0]
        batch, nv = len(setups), first.nv
        self.q0 = np.array([s.q0 for s in setups])
        self.work = work = np.zeros((integrator.WORK_ROWS, batch, nv))
        work[integrator.Q], work[integrator.V] = self.q0, np.array([s.v0 for s in setups])
        for b, setup in enumerate(setups):
            work[integrator.VISCOUS, b], work[integrator.COULOMB, b], \
                work[integrator.SMOOTHING, b] = setup.loop_rows()
        #: Each run's implicit-friction step (:mod:`.implicit_friction`) or None (RK4), and
        #: which runs take one (None: none does, the RK4 path untouched).
        self.implicit = [setup.friction_step() for setup in setups]
        runs = np.array([step is not None for step in self.implicit])
        self.implicit_runs = runs if runs.any() else None
        self.out = np.zeros((layout.N_ROWS, batch, nv))  # run b's diagnostics: out[:, b]
        self.codes = np.zeros(batch, dtype=np.int64)
        self.bad = np.full(batch, -1, dtype=np.int64)
        self.alive = np.ones(batch, dtype=np.bool_)
        self.guard_hits = np.zeros(batch, dtype=np.int64)
        self.log = np.zeros((first.n_rec, batch, nv + 3 * nv))  # q | v | tau | s per run
        self.tau, self.acc = np.zeros((batch, nv)), np.zeros((batch, nv))
        self.aba_all = _aba_of_all(plant, plants, threads, work[integrator.QS],
                                   work[integrator.VS], work[integrator.TAUS], self.acc)
        self.nominal_pool = pin.ModelPool(controller.model, threads)  # the controller's RNEA
        self.failures: dict[int, SimulationDivergedError] = {}
        # the shared reference's record (without one, each run holds its own q0)
        self.shared = first.reference is not None
        self.records = ([first.recording()] if self.shared
                        else [s.recording() for s in setups])
        self.bounds = [b for b in (controller.torque_limit, first.limit) if b is not None]

    def run(self) -> list:
        """Advance every run to the end; each run's Result or error, in order."""
        first = self.first
        for start, stop in first.chunks():
            refs = self._references(start, stop)
            ext = self._external(start, stop)
            noise = self._noise(stop - start)
            self._advance(start, stop, refs, ext, noise)
        return [self._outcome(b) for b in range(len(self.setups))]

    def _references(self, start: int, stop: int):
        """The chunk's references: shared (1, nv) rows per instant, or each run's q0 held."""
        first = self.first
        if not self.shared:
            zeros = np.zeros_like(self.q0)
            for record, setup in zip(self.records, self.setups, strict=True):
                record.begin_chunk(start, stop, *setup.references(start, stop)[:2])
            return None, (self.q0, zeros, zeros)
        q_ref, v_ref, a_ref = first.references(start, stop)
        self.records[0].begin_chunk(start, stop, q_ref, v_ref)
        return (q_ref, v_ref, a_ref), None

    def _external(self, start: int, stop: int):
        first = self.first
        if all(setup.disturbance is None for setup in self.setups):
            return None
        h, substeps = first.dt / first.substeps, first.substeps
        ext = np.zeros((len(self.setups), 3 * (stop - start) * substeps, first.nv))
        for b, setup in enumerate(self.setups):
            grid = setup.external(start * substeps, stop * substeps, h)
            if grid is not None:
                ext[b] = grid
        return ext

    def _noise(self, count: int):
        if all(setup.noise is None for setup in self.setups):
            return None
        nv = self.first.nv
        noise_q, noise_v = np.zeros((len(self.setups), count, nv)), np.zeros(
            (len(self.setups), count, nv))
        for b, setup in enumerate(self.setups):
            drawn_q, drawn_v = setup.noise_draw(count)
            if drawn_q is not None:
                noise_q[b], noise_v[b] = drawn_q, drawn_v
        return noise_q, noise_v

    def _advance(self, start: int, stop: int, refs, ext, noise) -> None:
        """Control periods start .. stop - 1 of every live run."""
        first, work, alive, log = self.first, self.work, self.alive, self.log
        shared_refs, held_refs = refs
        q, v = work[integrator.Q], work[integrator.V]
        s_rows, tau, acc = self.out[layout.S], self.tau, self.acc
        substeps, every, velocity_bound = first.substeps, first.every, first.velocity_bound
        h = first.dt / substeps
        stride = 1 if ext is not None else 0
        ext = np.zeros((len(self.setups), 1, first.nv)) if ext is None else ext
        aba_all, bad = self.aba_all, self.bad
        compiled = self.controller.batch_kernel()  # the compiled law, called directly
        for k in range(start, stop):
            if noise is not None:
                measured = q + noise[0][:, k - start], v + noise[1][:, k - start]
            else:
                measured = q, v
            if shared_refs is None:
                references = held_refs
            else:
                i = k - start
                references = tuple(x[i:i + 1] for x in shared_refs)
            self._torques(k, measured, references, compiled)
            log_row = k // every if k % every == 0 else -1
            for sub in range(substeps):
                row = 3 * ((k - start) * substeps + sub) * stride
                integrator.rk4_begin_batch(work, tau, s_rows, log, log_row if sub == 0 else -1,
                                           ext, row, alive)
                rk4 = alive
                if self.implicit_runs is not None:  # those runs step here, the rest by RK4
                    self._implicit_steps(k + 1)
                    rk4 = alive & ~self.implicit_runs
                    if not rk4.any():
                        continue
                for index, offset in ((0, 1), (1, 1), (2, 2)):
                    aba_all()
                    integrator.rk4_stage_batch(index, h, work, acc, ext, row + offset * stride,
                                               rk4)
                aba_all()
                if integrator.rk4_finish_batch(h, work, acc, rk4, velocity_bound, bad):
                    self._fail(np.flatnonzero(rk4 & (bad >= 0)), k + 1,
                               "state not finite or beyond the velocity bound "
                               f"({velocity_bound:g} rad/s)", joints=bad)

    def _torques(self, k: int, measured, references, compiled) -> None:
        """Period k's torques of every live run [N m], into ``self.tau``.

        The compiled law at the measured (q, v) and the references (q_ref, v_ref, a_ref),
        RNEA of its a_cmd at its state (computed torque's mid-period one), the joint
        dynamics fed forward, clipped to the controller's then the actuators' bounds.
        """
        (q_meas, v_meas), (q_ref, v_ref, a_ref) = measured, references
        kernel, law, gains = compiled
        out, tau, alive, codes = self.out, self.tau, self.alive, self.codes
        if kernel(law, q_meas, q_ref, v_meas, v_ref, a_ref, gains, out, codes, alive,
                  self.guard_hits):
            self._fail(np.flatnonzero(alive & (codes < 0)), k,
                       "the controller overflowed or saw a non-finite state")
        q_rnea, v_rnea = self.controller.torque_state(q_meas, v_meas, out)
        pin.rneaInParallel(self.threads, self.nominal_pool, q_rnea.T, v_rnea.T,
                           out[layout.A_CMD].T, tau.T)
        self.controller.add_joint_dynamics(v_ref, tau, out[layout.E])  # friction fed forward
        for bound in self.bounds:  # the controller's, then the actuators'
            np.minimum(tau, bound, out=tau)
            np.maximum(tau, -bound, out=tau)

    def _implicit_steps(self, k: int) -> None:
        """Each live run's implicit-friction step, as the serial loop's (TAUS = τ + τ_ext)."""
        q, v, taus = self.work[integrator.Q], self.work[integrator.V], self.work[integrator.TAUS]
        for b, step in enumerate(self.implicit):
            if step is not None and self.alive[b]:
                failed = step(q[b], v[b], taus[b])[1]
                if failed:
                    self._fail(np.array([b]), k, failed)

    def _recording(self, b: int) -> Recording:
        record = self.records[0 if self.shared else b]
        return Recording(self.log[:, b, :], record.q_ref, record.v_ref, record.every)

    def _fail(self, runs, k: int, message: str, joints=None) -> None:
        """Stop ``runs`` at instant k with their errors; park them at a harmless state."""
        q, v = self.work[integrator.Q], self.work[integrator.V]
        for b in runs.tolist():
            joint = None if joints is None else int(joints[b])
            self.failures[b] = self.setups[b].diverged(k, message, q[b], v[b],
                                                       self._recording(b), joint=joint)
            self.alive[b] = False
            q[b], v[b] = self.q0[b], 0.0  # a harmless state for the parallel calls

    def _outcome(self, b: int):
        if b in self.failures:
            return self.failures[b]
        setup = self.setups[b]
        q, v = self.work[integrator.Q], self.work[integrator.V]
        return setup.result(self._recording(b), setup.n_rec, q[b].copy(), v[b].copy(),
                            counters={"calls": setup.steps,
                                      "guard_hits": int(self.guard_hits[b])})


def _aba_of_all(plant, plants, threads, qs, vs, taus, acc):
    """A call writing every run's ABA (WORLD convention, as the serial simulator) into acc."""
    if plants is None:
        pool = pin.ModelPool(plant, threads)

        def shared() -> None:
            pin.abaInParallel(threads, pool, qs.T, vs.T, taus.T, acc.T)

        return shared
    # row views made once (the arrays are never reallocated): no indexing in the loop
    runs = [(model, model.createData(), qs[b], vs[b], taus[b], acc[b])
            for b, model in enumerate(plants)]
    aba, world = pin.aba, pin.Convention.WORLD

    def each() -> None:
        for model, data, q, v, tau, out in runs:
            out[:] = aba(model, data, q, v, tau, world)

    return each
