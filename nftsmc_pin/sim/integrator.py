r"""Classic fourth-order Runge-Kutta for the plant, in compiled pieces around ``pin.aba``.

One RK4 step of length h for q̇ = v, v̇ = ABA(q, v, τ + τ_ext(t) + τ_f(v)):

.. math::

    k_i^v = \mathrm{ABA}(q_i, v_i, \tau_i), \quad
    q_{i+1} = q \oplus c_{i+1} h\, v_i, \quad v_{i+1} = v + c_{i+1} h\, k_i^v,

with c = (0, 1/2, 1/2, 1) and weights (1, 2, 2, 1)/6 for the update
q ← q ⊕ h/6 Σ w_i v_i, v ← v + h/6 Σ w_i k_i^v. The ⊕ is ``pin.integrate`` on manifold
models; on vector-space models (nq = nv) it is an addition done here. τ is held over the
step (zero-order hold); τ_ext is sampled at the stage times t, t + h/2, t + h.

Each kernel does all the element-wise work between two ABA calls in one call: in NumPy
that work would cost about as much again as the four ABA calls themselves.
"""

from __future__ import annotations

import math

import numba as nb

_OPTIONS = {"cache": True, "nogil": True, "error_model": "numpy"}
_V = nb.float64[:]
_M = nb.float64[:, :]


# Rows of the work array the kernels share, each of length nv. On vector-space models the
# state q lives in row Q; on manifold models q is a separate (nq,) array and row Q is unused.
Q, V, TAU, QS, VS, DQ, TAUS, VEL_SUM, ACC_SUM, VISCOUS, COULOMB, SMOOTHING = range(12)
WORK_ROWS = 12
#: RK4 stage coefficients (c of the next stage) and weights (of the stage just evaluated).
_C = (0.5, 0.5, 1.0)
_W = (1.0, 2.0, 2.0)

_ARGS = {"begin": nb.void(_M, _V, _V, _V, _M, nb.int64, _M, nb.int64, nb.boolean),
         "stage": nb.void(nb.int64, nb.float64, _M, _V, _M, nb.int64, nb.boolean),
         "finish": nb.int64(nb.float64, _M, _V, nb.boolean, nb.float64)}


@nb.njit(inline="always")
def _friction(work, i, velocity):
    """τ_f = −b v − F_c tanh(v / v_s) for joint i (no tanh without Coulomb friction)."""
    viscous = -work[VISCOUS, i] * velocity
    if work[COULOMB, i] == 0.0:
        return viscous
    return viscous - work[COULOMB, i] * math.tanh(velocity / work[SMOOTHING, i])


@nb.njit(inline="always")
def _begin(work, q, tau, s, log, k, ext, row, vector_space):
    nq, nv = q.shape[0], work.shape[1]
    if k >= 0:
        for i in range(nq):
            log[k, i] = q[i]
        for i in range(nv):
            log[k, nq + i] = work[V, i]
            log[k, nq + nv + i] = tau[i]
            log[k, nq + 2 * nv + i] = s[i]
    for i in range(nv):
        if vector_space:
            work[QS, i] = work[Q, i]
        work[TAU, i] = tau[i]
        work[VS, i] = work[V, i]
        work[TAUS, i] = tau[i] + ext[row, i] + _friction(work, i, work[V, i])
        work[VEL_SUM, i] = 0.0
        work[ACC_SUM, i] = 0.0


@nb.njit(inline="always")
def _stage(index, h, work, acc, ext, row, vector_space):
    c, weight = _C[index], _W[index]
    for i in range(work.shape[1]):
        work[VEL_SUM, i] += weight * work[VS, i]
        work[ACC_SUM, i] += weight * acc[i]
        work[DQ, i] = c * h * work[VS, i]
        if vector_space:
            work[QS, i] = work[Q, i] + work[DQ, i]
        work[VS, i] = work[V, i] + c * h * acc[i]
        work[TAUS, i] = work[TAU, i] + ext[row, i] + _friction(work, i, work[VS, i])


@nb.njit(inline="always")
def _finish(h, work, acc, vector_space, velocity_bound):
    for i in range(work.shape[1]):
        work[DQ, i] = h / 6.0 * (work[VEL_SUM, i] + work[VS, i])
        if vector_space:
            work[Q, i] += work[DQ, i]
        work[V, i] += h / 6.0 * (work[ACC_SUM, i] + acc[i])
        if not (math.isfinite(work[DQ, i]) and math.isfinite(work[V, i])
                and abs(work[V, i]) <= velocity_bound):
            return i
    return -1


@nb.njit(_ARGS["begin"], **_OPTIONS)
def rk4_begin(work, q, tau, s, log, k, ext, row, vector_space):
    """Stage 1: the stage state is (q, v); its torque τ + τ_ext[row] + τ_f(v).

    Keeps τ (row TAU) for the other stages. With ``k >= 0`` it also logs row k: q, v, τ
    and the sliding variable s side by side.
    """
    _begin(work, q, tau, s, log, k, ext, row, vector_space)


@nb.njit(_ARGS["stage"], **_OPTIONS)
def rk4_stage(index, h, work, acc, ext, row, vector_space):
    """Accumulate stage ``index`` (0, 1, 2) just evaluated (its ``acc``); form the next one.

    Writes the next stage's tangent increment DQ = c h v_stage (and, on vector spaces,
    QS = q + DQ), VS = v + c h acc and its torque TAUS = τ + τ_ext[row] + τ_f(VS).
    """
    _stage(index, h, work, acc, ext, row, vector_space)


@nb.njit(_ARGS["finish"], **_OPTIONS)
def rk4_finish(h, work, acc, vector_space, velocity_bound):
    """Combine the four stages into the new (q, v), in place (DQ gets q's increment).

    Returns -1, or the index of the first joint whose new state is not finite or whose
    velocity exceeds ``velocity_bound`` (the state is then left partly updated).
    """
    return _finish(h, work, acc, vector_space, velocity_bound)


# Batches of runs on one vector-space plant (nftsmc_pin.sim.batched): the work array is
# (WORK_ROWS, B, nv), so that each row kind, e.g. work[QS], is a (B, nv) block whose
# transpose is the column-major (nv, B) matrix Pinocchio's parallel ABA takes without a
# copy. Run b's slice work[:, b, :] goes through the same code as a single run.

@nb.njit(**_OPTIONS)
def rk4_begin_batch(work, tau, s, log, k, ext, row, alive):
    """:func:`rk4_begin` for each live run b.

    ``tau``, ``s`` are (B, nv), ``ext`` (B, ., nv); ``log`` is (N, B, columns), so that the
    rows of one instant are side by side in memory.
    """
    for b in range(work.shape[1]):
        if alive[b]:
            run = work[:, b, :]
            _begin(run, run[Q], tau[b], s[b], log[:, b, :], k, ext[b], row, True)


@nb.njit(**_OPTIONS)
def rk4_stage_batch(index, h, work, acc, ext, row, alive):
    """:func:`rk4_stage` for each live run; ``acc`` is (B, nv)."""
    for b in range(work.shape[1]):
        if alive[b]:
            _stage(index, h, work[:, b, :], acc[b], ext[b], row, True)


@nb.njit(**_OPTIONS)
def rk4_finish_batch(h, work, acc, alive, velocity_bound, bad):
    """:func:`rk4_finish` for each live run; ``bad[b]`` gets its return value.

    Returns how many live runs diverged at this step.
    """
    diverged = 0
    for b in range(work.shape[1]):
        if alive[b]:
            bad[b] = _finish(h, work[:, b, :], acc[b], True, velocity_bound)
            diverged += bad[b] >= 0
    return diverged
