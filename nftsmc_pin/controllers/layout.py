"""What the compiled laws and their Python side agree on: the rows they write, their codes.

A controller keeps one ``out`` array of :data:`N_ROWS` rows of nv values, written by the
compiled kernel (:mod:`.kernels`) at every call:

* ``A_CMD``: the commanded acceleration, whose RNEA torque the controller returns;
* ``S``: the sliding variable; ``E``, ``ED``: the error e and its rate ė;
* ``Q``, ``V``: the state the law saw;
* ``EXTRA`` onwards: the law's own rows (NFTSMC's three parts of a_cmd, TSMC's guard,
  computed torque's state predicted half a period ahead).

The kernel returns a count >= 0 (the joints where TSMC's singularity guard acted) or one
of the negative codes below. :func:`saturation` is the one compiled helper the laws share
with nothing else.
"""

from __future__ import annotations

import numba as nb

#: Options of every compiled law: cached on disk, releasing the GIL, IEEE arithmetic.
OPTIONS = {"cache": True, "nogil": True, "fastmath": False, "error_model": "numpy"}

# Rows of ``out``.
A_CMD, S, E, ED, Q, V, EXTRA = 0, 1, 2, 3, 4, 5, 6
N_ROWS = EXTRA + 3

# Return codes.
NONFINITE_INPUT, BAD_SIZE, NONFINITE_OUTPUT = -1, -2, -3


@nb.njit(inline="always", **OPTIONS)
def saturation(x):
    """sat(x): x clipped to [-1, 1]."""
    return min(1.0, max(-1.0, x))
