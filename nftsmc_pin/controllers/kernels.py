"""The compiled machinery every law shares (numba): checks, errors, rows, batches.

One kernel call evaluates a law for all joints and writes the commanded acceleration;
the caller turns it into torques with one RNEA call. Doing the whole per-joint law in
compiled code is what keeps a controller step within a few RNEA calls: in NumPy each of
its ~25 element-wise operations would cost about one RNEA call on its own.

Each law's own arithmetic is in its file (``nftsmc.joint``, ``smc.joint``, ...), compiled
into the kernels here and dispatched on the law's kernel id; the layout of ``out`` and the
return codes are :mod:`.layout`'s. With ``subtract_ref`` false, ``q`` already holds the
tangent-space error e = q ⊖ q_ref (manifold joints) and ``q_ref`` is ignored.

numba's on-disk cache knows only this file: the kernels' names carry a digest of the
laws' files (and of :mod:`.signs` and :mod:`.layout`), so that editing a law compiles the
kernels anew instead of loading a stale copy.
"""

from __future__ import annotations

import hashlib
import math
from pathlib import Path

import numba as nb

from . import computed_torque, layout, nftsmc, signs, smc, tsmc

#: The compiled laws, by kernel id.
LAWS = {nftsmc.KERNEL: nftsmc, smc.KERNEL: smc, tsmc.KERNEL: tsmc,
        computed_torque.KERNEL: computed_torque}

_DIGEST = hashlib.sha256(b"".join(Path(module.__file__).read_bytes() for module in
                                  (*LAWS.values(), signs, layout))).hexdigest()[:12]

_VECTOR = nb.float64[:]
_MATRIX = nb.float64[:, :]
_SIGNATURE = nb.int64(nb.int64, _VECTOR, _VECTOR, _VECTOR, _VECTOR, _VECTOR, _MATRIX, _MATRIX,
                      nb.boolean)


def _compiled(function, signature=None):
    """``function`` compiled with the laws' options, its cache entry named by :data:`_DIGEST`."""
    function.__qualname__ = f"{function.__name__}_{_DIGEST}"
    if signature is None:
        return nb.njit(**layout.OPTIONS)(function)
    return nb.njit(signature, **layout.OPTIONS)(function)


@nb.njit(inline="always", **layout.OPTIONS)
def _joint_law(law, e, ed, a_ref, gains, i, out):
    """Dispatch to the law's ``joint``: (a_cmd, s, guard hit)."""
    if law == nftsmc.KERNEL:
        return nftsmc.joint(e, ed, a_ref, gains, i, out)
    if law == smc.KERNEL:
        return smc.joint(e, ed, a_ref, gains, i, out)
    if law == tsmc.KERNEL:
        return tsmc.joint(e, ed, a_ref, gains, i, out)
    return computed_torque.joint(e, ed, a_ref, gains, i, out)


@nb.njit(inline="always", **layout.OPTIONS)
def _law(law, q, q_ref, v, v_ref, a_ref, gains, out, subtract_ref):
    """The per-joint law for one state; shared by :func:`control_step` and :func:`control_batch`."""
    nv = out.shape[1]
    if (q.shape[0] != nv or v.shape[0] != nv or v_ref.shape[0] != nv
            or a_ref.shape[0] != nv or (subtract_ref and q_ref.shape[0] != nv)):
        return layout.BAD_SIZE
    guard_hits = 0
    for i in range(nv):
        e = q[i] - q_ref[i] if subtract_ref else q[i]
        ed = v[i] - v_ref[i]
        if not (math.isfinite(e) and math.isfinite(ed) and math.isfinite(a_ref[i])
                and math.isfinite(q[i]) and math.isfinite(v[i])):
            return layout.NONFINITE_INPUT
        out[layout.E, i] = e
        out[layout.ED, i] = ed
        out[layout.Q, i] = q[i]
        out[layout.V, i] = v[i]  # before the law: computed torque's mid-period form reads it
        a_cmd, s, hit = _joint_law(law, e, ed, a_ref[i], gains, i, out)
        guard_hits += hit
        if not math.isfinite(a_cmd):
            return layout.NONFINITE_OUTPUT
        out[layout.A_CMD, i] = a_cmd
        out[layout.S, i] = s
    return guard_hits


def control_step(law, q, q_ref, v, v_ref, a_ref, gains, out, subtract_ref):
    """Evaluate ``law`` for every joint; see the module docstring and :mod:`.layout`.

    Gains per law (rows of ``gains``): each law's ``joint`` names them. An explicit
    signature: any other argument type (a list, an integer or read-only array) raises
    TypeError at once instead of compiling a new specialisation; the caller then converts
    the arguments and calls again.
    """
    return _law(law, q, q_ref, v, v_ref, a_ref, gains, out, subtract_ref)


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


control_step = _compiled(control_step, _SIGNATURE)
control_batch = _compiled(control_batch)
