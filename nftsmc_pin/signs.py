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
without overflow for large z or j and without cancellation near 0.

Reference: L. Chaouech, M. Soltani, A. J. Telmoudi, A. Chaari, "Scalar Sign
Function-Based NFTSMC for 2-DOF Robotic Arms", eqs. 5-7.
"""

from __future__ import annotations

import numbers

import numpy as np

from .exceptions import InvalidGainError


def check_order(j, owner: str = "sign_j") -> int | None:
    """Validate a sign_j order: a positive even integer, or None for the exact sign.

    Raises:
        InvalidGainError: odd, non-integer or non-positive ``j``.
    """
    if j is None:
        return None
    if isinstance(j, bool) or not isinstance(j, numbers.Integral) or j < 2 or j % 2:
        raise InvalidGainError(
            f"{owner}: j must be a positive even integer (odd orders leave [-1, 1]) "
            f"or None for the exact sign; got {j!r}"
        )
    return int(j)


def sign_j(z, j: int | None = 2):
    """Evaluate the paper's smooth sign function of eq. 7, element-wise.

    Args:
        z: a real number or array.
        j: a positive even order; ``None`` gives the exact sign (0 at 0) for comparisons.

    Returns:
        An array (a float for scalar input) of values in [-1, 1].
    """
    j = check_order(j)
    z = np.asarray(z, dtype=np.float64)
    if j is None:
        result = np.sign(z)
    else:
        with np.errstate(divide="ignore", over="ignore"):  # 1/z of discarded entries
            w = np.where(np.abs(z) > 1.0, 1.0 / z, z)
            result = np.tanh(j * np.arctanh(w))
    return float(result) if result.ndim == 0 else result


def sig(x, alpha: float, j: int | None = 2):
    """The paper's power notation sig^α(x) = |x|^α sign_j(x), element-wise."""
    x = np.asarray(x, dtype=np.float64)
    result = np.abs(x) ** alpha * sign_j(x, j)
    return float(result) if np.ndim(result) == 0 else result
