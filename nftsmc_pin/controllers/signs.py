r"""The smooth "scalar sign" function of the paper (eq. 7) and the power notation sig^α.

For an integer order j, the paper approximates sign(z) by

.. math::

    \operatorname{sign}_j(z) = \frac{(1+z)^j - (1-z)^j}{(1+z)^j + (1-z)^j},

which tends to sign(z) as j grows. For even j it stays in [-1, 1] (for odd j it does
not, which is why odd orders are refused here), it is odd in z, smooth, and
``sign_j(z) = sign_j(1/z)``: it equals ±1 at z = ±1 and falls back towards 0 for
|z| > 1, so with j = 2, ``sign_2(z) = 2z / (1 + z^2)``.

Evaluation: with ``w = z`` for |z| <= 1 and ``w = 1/z`` otherwise, and since
((1+w)/(1-w))^j = exp(2 j artanh w), ``sign_j(z) = tanh(j artanh w)``: the same function,
without overflow for large z or j and without cancellation near 0; for j = 2 it is
2w / (1 + w²). One compiled function, :data:`smooth_sign`, evaluates it everywhere: in
the controllers' kernels (on numbers), and element-wise on arrays in :func:`sign_j`, in
the controllers' diagnostics and in the robust design, so that they all agree bit for bit.

Reference: L. Chaouech, M. Soltani, A. J. Telmoudi, A. Chaari, "Scalar Sign
Function-Based NFTSMC for 2-DOF Robotic Arms", eqs. 5-7.
"""

from __future__ import annotations

import math
import numbers

import numba as nb
import numpy as np

from ..checks import _got, _short, real_array
from ..exceptions import InvalidGainError, InvalidInputError, NonFiniteInputError, NumericalError

#: The largest order accepted, 2**53: every even integer up to it is exact in float64 (the
#: compiled laws store j with their other gains as float64 and read it back as an int64).
#: Beyond about j = 1e17 sign_j is the exact sign anyway, except within 1e-17 of 0.
J_MAX = 2**53


@nb.vectorize(["float64(float64, float64)"], cache=True, nopython=True)
def smooth_sign(z, j):
    """sign_j(z) of eq. 7 for an even order j >= 2, the exact sign for j = 0 (a NumPy ufunc).

    ``j`` is a float64 (the compiled laws store it with their other gains); NaN gives NaN,
    ±inf gives 0 (±1 for the exact sign). Callable from compiled code on numbers and from
    Python on arrays, with broadcasting (one order per joint).
    """
    if j == 0.0:
        if z > 0.0:
            return 1.0
        if z < 0.0:
            return -1.0
        return 0.0 if z == 0.0 else z  # 0, or NaN for NaN
    w = 1.0 / z if abs(z) > 1.0 else z
    if j == 2.0:
        return 2.0 * w / (1.0 + w * w)
    return math.tanh(j * math.atanh(w))


def order_value(j: int | None) -> float:
    """A checked order as :data:`smooth_sign` takes it: 0.0 for the exact sign (None)."""
    return 0.0 if j is None else float(j)


def check_order(j, owner: str = "sign_j") -> int | None:
    """Validate a sign_j order: an even integer in [2, :data:`J_MAX`], or None (exact sign).

    Python and NumPy integers are accepted; bools and floats (even 2.0) are refused, so
    that nothing is silently truncated.

    Raises:
        InvalidGainError: odd, non-integer, below 2 or above ``J_MAX``.
    """
    if j is None:
        return None
    if (isinstance(j, bool | np.bool_) or not isinstance(j, numbers.Integral) or j < 2
            or j % 2 or j > J_MAX):
        raise InvalidGainError(
            f"{owner}: j must be a positive even integer (2 <= j <= 2**53; odd orders leave "
            f"[-1, 1]) or None for the exact sign; got {_short(j)} ({type(j).__name__})"
        )
    return int(j)


def _real(name: str, value) -> np.ndarray:
    array = real_array(value)
    if array is None:
        raise InvalidInputError(f"{name} must be real numbers; got {_got(value)}")
    if np.isnan(array).any():
        bad = np.flatnonzero(np.isnan(array)).tolist()
        raise NonFiniteInputError(f"{name} is NaN at index {bad}: {array.tolist()}")
    return array


def sign_j(z, j: int | None = 2):
    """Evaluate the paper's smooth sign function of eq. 7, element-wise.

    Args:
        z: a real number or array; ±inf gives 0, the limit of sign_j (±1 for the exact sign).
        j: an even order in [2, :data:`J_MAX`]; ``None`` gives the exact sign (0 at 0).

    Returns:
        An array (a float for scalar input) of values in [-1, 1].

    Raises:
        InvalidGainError: a bad order (see :func:`check_order`).
        InvalidInputError: ``z`` is not real numbers (None, complex, text).
        NonFiniteInputError: ``z`` holds NaN.
    """
    j = check_order(j)
    result = sign_j_values(_real("sign_j: z", z), j)
    return float(result) if result.ndim == 0 else result


def sign_j_values(z: np.ndarray, j: int | None) -> np.ndarray:
    """:func:`sign_j` without argument checks, for the library's own diagnostics.

    ``z`` is a float64 array and ``j`` a checked order; NaN in, NaN out.
    """
    with np.errstate(divide="ignore", over="ignore", invalid="ignore"):  # atanh(±1) = ±inf
        return smooth_sign(np.asarray(z, dtype=np.float64), order_value(j))


def sig(x, alpha: float, j: int | None = 2):
    """The paper's power notation sig^α(x) = |x|^α sign_j(x), element-wise.

    Args:
        x: finite real numbers.
        alpha: the power, a finite real number >= 0 (|0|^α with α < 0 is infinite).
        j: the order of sign_j, as in :func:`sign_j`.

    Raises:
        InvalidGainError: ``alpha`` or ``j`` violates its constraint.
        InvalidInputError: ``x`` is not real numbers; NonFiniteInputError: NaN or inf.
        NumericalError: |x|^α overflows float64 (the message gives the largest |x|).
    """
    if (isinstance(alpha, bool | np.bool_) or not isinstance(alpha, numbers.Real)
            or not (math.isfinite(alpha) and alpha >= 0)):
        raise InvalidGainError(f"sig: alpha must be a finite real number >= 0; got "
                               f"{_short(alpha)} ({type(alpha).__name__})")
    x = _real("sig: x", x)
    if not np.isfinite(x).all():
        raise NonFiniteInputError(f"sig: x is not finite at index "
                                  f"{np.flatnonzero(~np.isfinite(x)).tolist()}")
    with np.errstate(over="ignore"):
        power = np.abs(x) ** float(alpha)
    if not np.isfinite(power).all():
        raise NumericalError(f"sig: |x|^alpha overflows float64 for alpha = {alpha:g} at "
                             f"|x| = {float(np.abs(x).max()):g}")
    result = power * sign_j_values(x, check_order(j))  # x is checked above
    return float(result) if np.ndim(result) == 0 else result
