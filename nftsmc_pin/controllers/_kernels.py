"""Compiled per-joint control laws (numba).

One kernel evaluates any of the library's laws for all joints in a single call and
writes the commanded acceleration; the caller turns it into torques with one RNEA call.
Doing the whole per-joint law in compiled code is what keeps a controller step within a
few RNEA calls: in NumPy each of its ~25 element-wise operations would cost about one
RNEA call on its own.

Layout, shared with :mod:`nftsmc_pin.controllers.base`:

* ``gains[k, i]``: parameter k of joint i (the order is each law's, below);
* ``out[r, i]``: rows ``A_CMD``, ``S``, ``E``, ``ED``, ``Q``, ``V``, then the law's own rows;
* the return value: a non-negative count (joints where TSMC's singularity guard acted),
  or one of the negative codes ``NONFINITE_INPUT``, ``BAD_SIZE``, ``NONFINITE_OUTPUT``.

With ``subtract_ref`` false, ``q`` already holds the tangent-space error e = q ⊖ q_ref
(manifold joints) and ``q_ref`` is ignored.
"""

from __future__ import annotations

import math

import numba as nb

# Laws.
NFTSMC, SMC, TSMC, COMPUTED_TORQUE = 0, 1, 2, 3
# Rows of ``out``.
A_CMD, S, E, ED, Q, V, EXTRA = 0, 1, 2, 3, 4, 5, 6
# NFTSMC's extra rows: the three accelerations whose torques are τ_eq, τ_sw, τ_c.
A_EQ, A_SW, A_C = EXTRA, EXTRA + 1, EXTRA + 2
# TSMC's extra row: 1.0 where the singularity guard acted at the last call.
GUARD = EXTRA
N_ROWS = EXTRA + 3
# Return codes.
NONFINITE_INPUT, BAD_SIZE, NONFINITE_OUTPUT = -1, -2, -3

_OPTIONS = {"cache": True, "nogil": True, "fastmath": False, "error_model": "numpy"}


@nb.njit(**_OPTIONS)
def smooth_sign(z, j):
    """sign_j(z) of eq. 7 for even j >= 2, and the exact sign for j == 0."""
    if j == 0:
        if z > 0.0:
            return 1.0
        if z < 0.0:
            return -1.0
        return 0.0
    w = 1.0 / z if abs(z) > 1.0 else z
    if j == 2:
        return 2.0 * w / (1.0 + w * w)
    return math.tanh(j * math.atanh(w))


@nb.njit(**_OPTIONS)
def saturation(x):
    """sat(x): x clipped to [-1, 1]."""
    return min(1.0, max(-1.0, x))


_VECTOR = nb.float64[:]
_MATRIX = nb.float64[:, :]
_SIGNATURE = nb.int64(nb.int64, _VECTOR, _VECTOR, _VECTOR, _VECTOR, _VECTOR, _MATRIX, _MATRIX,
                      nb.boolean)


@nb.njit(inline="always", **_OPTIONS)
def _law(law, q, q_ref, v, v_ref, a_ref, gains, out, subtract_ref):
    """The per-joint law for one state; shared by :func:`control_step` and :func:`control_batch`."""
    nv = out.shape[1]
    if (q.shape[0] != nv or v.shape[0] != nv or v_ref.shape[0] != nv
            or a_ref.shape[0] != nv or (subtract_ref and q_ref.shape[0] != nv)):
        return BAD_SIZE
    guard_hits = 0
    for i in range(nv):
        e = q[i] - q_ref[i] if subtract_ref else q[i]
        ed = v[i] - v_ref[i]
        if not (math.isfinite(e) and math.isfinite(ed) and math.isfinite(a_ref[i])
                and math.isfinite(q[i]) and math.isfinite(v[i])):
            return NONFINITE_INPUT
        if law == NFTSMC:
            k1, k2, gamma, beta = gains[0, i], gains[1, i], gains[2, i], gains[3, i]
            j = int(gains[6, i])
            abs_e, abs_ed = abs(e), abs(ed)
            sign_ed = smooth_sign(ed, j)
            s = e + k1 * abs_e**gamma * smooth_sign(e, j) + k2 * abs_ed**beta * sign_ed
            a_eq = a_ref[i] - (abs_ed ** (2.0 - beta) * (1.0 + k1 * gamma * abs_e ** (gamma - 1.0))
                               * sign_ed / (k2 * beta))
            a_sw = -gains[4, i] * smooth_sign(s, j)
            a_c = -gains[5, i] * s
            out[A_EQ, i] = a_eq
            out[A_SW, i] = a_sw
            out[A_C, i] = a_c
            a_cmd = a_eq + a_sw + a_c
        elif law == SMC:
            lam = gains[0, i]
            s = ed + lam * e
            a_cmd = a_ref[i] - lam * ed - gains[1, i] * saturation(s / gains[2, i])
        elif law == TSMC:
            alpha, beta, eps = gains[0, i], gains[1, i], gains[4, i]
            abs_e = abs(e)
            s = ed + alpha * abs_e**beta * smooth_sign(e, 0)  # j = 0: the exact sign
            if abs_e < eps:
                abs_e = eps
                guard_hits += 1
                out[GUARD, i] = 1.0
            else:
                out[GUARD, i] = 0.0
            a_cmd = (a_ref[i] - alpha * beta * abs_e ** (beta - 1.0) * ed
                     - gains[2, i] * saturation(s / gains[3, i]))
        else:  # COMPUTED_TORQUE
            s = ed
            a_cmd = a_ref[i] - gains[0, i] * e - gains[1, i] * ed
        if not math.isfinite(a_cmd):
            return NONFINITE_OUTPUT
        out[A_CMD, i] = a_cmd
        out[S, i] = s
        out[E, i] = e
        out[ED, i] = ed
        out[Q, i] = q[i]
        out[V, i] = v[i]
    return guard_hits


# An explicit signature: any other argument type (a list, an integer or read-only array)
# raises TypeError at once instead of compiling a new specialisation; the caller then
# converts the arguments and calls again.
@nb.njit(_SIGNATURE, **_OPTIONS)
def control_step(law, q, q_ref, v, v_ref, a_ref, gains, out, subtract_ref):
    """Evaluate ``law`` for every joint; see the module docstring for the layout.

    Gains per law (rows of ``gains``):

    * NFTSMC: k1, k2, gamma, beta, rho + delta, K, j
    * SMC: lam, K, phi
    * TSMC: alpha, beta, K, phi, eps (the singularity guard)
    * COMPUTED_TORQUE: kp, kd
    """
    return _law(law, q, q_ref, v, v_ref, a_ref, gains, out, subtract_ref)


@nb.njit(**_OPTIONS)
def control_batch(law, q, q_ref, v, v_ref, a_ref, gains, out, codes, alive, guard_hits):
    """:func:`control_step` for a batch of runs on vector-space models, run b at row b.

    ``q``, ``v`` are (B, nv); ``q_ref``, ``v_ref``, ``a_ref`` are (B, nv), or (1, nv) for a
    reference shared by every run. ``out`` is (N_ROWS, B, nv): run b's diagnostics are
    ``out[:, b, :]``, so that ``out[A_CMD]`` is one contiguous block. ``codes`` (B,)
    receives each live run's return code; the guard hits are added to ``guard_hits``.
    Returns how many live runs failed (a negative code). The arithmetic is the single-run
    kernel's, so results are equal.
    """
    failures = 0
    shared = q_ref.shape[0] == 1
    for b in range(q.shape[0]):
        if not alive[b]:
            continue
        r = 0 if shared else b
        code = _law(law, q[b], q_ref[r], v[b], v_ref[r], a_ref[r], gains, out[:, b, :], True)
        codes[b] = code
        if code < 0:
            failures += 1
        else:
            guard_hits[b] += code
    return failures
