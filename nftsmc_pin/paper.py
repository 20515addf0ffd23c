"""The paper's setup as data, and its closed-form 2-link dynamics (eq. 3).

Reference: L. Chaouech, M. Soltani, A. J. Telmoudi and A. Chaari, "Scalar Sign
Function-Based NFTSMC for 2-DOF Robotic Arms". Table I gives the arm; Section IV-B the
gains of the three controllers; Section IV-A the initial state and the reference of
eq. 25. Nothing here is tuned: the values are the paper's.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from importlib import resources
from pathlib import Path

import numpy as np

from .checks import as_vector


@dataclass(frozen=True)
class TwoLinkArm:
    """Physical parameters of a planar 2-link arm with point masses at the link tips."""

    m1: float = 6.0  # [kg] mass at the tip of link 1
    m2: float = 4.0  # [kg] mass at the tip of link 2
    l1: float = 0.5  # [m] length of link 1
    l2: float = 0.4  # [m] length of link 2
    g: float = 9.81  # [m/s^2]


#: Table I of the paper.
TABLE_I = TwoLinkArm()

#: Section IV-B gains, keyword arguments of the controllers' constructors.
NFTSMC_GAINS = {"k1": 5.0, "k2": 0.8, "gamma": 1.5, "beta": 1.2, "rho": 0.7, "delta": 0.1,
                "K": 0.2, "j": 2}
SMC_GAINS = {"lam": 1.0, "K": 10.0, "phi": 0.006}
TSMC_GAINS = {"alpha": 1.45, "beta": 0.7, "K": 180.0, "phi": 0.004}
#: The three controllers of Section IV by their laws' names, in Table II's order, and
#: their gains.
PAPER_GAINS = {"nftsmc": NFTSMC_GAINS, "tsmc": TSMC_GAINS, "smc": SMC_GAINS}

#: Section IV-A initial state [rad], [rad/s] and duration [s].
Q0 = np.array([math.pi / 3, math.pi / 3])
V0 = np.zeros(2)
DURATION = 20.0

#: Table II of the paper: IAE per joint [rad s] and control effort ∫τ² dt per joint [N² m² s].
TABLE_II = {
    "NFTSMC": {"iae": [0.094, 0.377], "effort": [15340.471, 395.133]},
    "TSMC": {"iae": [0.108, 0.565], "effort": [15624.659, 3238.157]},
    "SMC": {"iae": [0.327, 1.079], "effort": [14719.537, 371.557]},
}


def paper_urdf() -> Path:
    """Path of ``two_link.urdf``, the paper's arm, wherever the package is installed.

    Wheels carry the file inside the package (``nftsmc_pin/data``); a source checkout
    (editable install) has it at ``urdf/two_link.urdf`` beside the package.
    """
    packaged = resources.files("nftsmc_pin") / "data" / "two_link.urdf"
    if packaged.is_file():
        return Path(str(packaged))
    checkout = Path(__file__).resolve().parent.parent / "urdf" / "two_link.urdf"
    if checkout.is_file():
        return checkout
    from .exceptions import URDFNotFoundError

    raise URDFNotFoundError(
        "two_link.urdf is missing from this installation of nftsmc-pin "
        f"(looked in {packaged} and {checkout}); reinstall the package"
    )


def eq3_dynamics(q, v, arm: TwoLinkArm = TABLE_I) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    r"""The paper's closed-form M(q), C(q, v) and G(q) of the 2-link arm (eq. 3).

    With ``h = m2 l1 l2 sin(q2)``:

    .. math::

        M = \begin{bmatrix} (m_1+m_2) l_1^2 + m_2 l_2^2 + 2 m_2 l_1 l_2 \cos q_2 &
                             m_2 l_2^2 + m_2 l_1 l_2 \cos q_2 \\
                             m_2 l_2^2 + m_2 l_1 l_2 \cos q_2 & m_2 l_2^2 \end{bmatrix},
        \quad
        C = \begin{bmatrix} -h \dot q_2 & -h (\dot q_1 + \dot q_2) \\
                             h \dot q_1 & 0 \end{bmatrix},

        G = \begin{bmatrix} (m_1+m_2) g l_1 \cos q_1 + m_2 g l_2 \cos(q_1+q_2) \\
                             m_2 g l_2 \cos(q_1+q_2) \end{bmatrix}.

    Angles are measured from the horizontal [rad]; M in [kg m^2], C in [kg m^2/s],
    G in [N m]. An independent reference for Pinocchio on ``two_link.urdf``.
    """
    q1, q2 = as_vector("q", q, 2)
    v1, v2 = as_vector("v", v, 2)
    m1, m2, l1, l2, g = arm.m1, arm.m2, arm.l1, arm.l2, arm.g
    c2 = math.cos(q2)
    h = m2 * l1 * l2 * math.sin(q2)
    m12 = m2 * l2**2 + m2 * l1 * l2 * c2
    mass = np.array([[(m1 + m2) * l1**2 + m2 * l2**2 + 2 * m2 * l1 * l2 * c2, m12],
                     [m12, m2 * l2**2]])
    coriolis = np.array([[-h * v2, -h * (v1 + v2)], [h * v1, 0.0]])
    g12 = m2 * g * l2 * math.cos(q1 + q2)
    grav = np.array([(m1 + m2) * g * l1 * math.cos(q1) + g12, g12])
    return mass, coriolis, grav


def eq25_reference():
    """The paper's reference trajectory (eq. 25), with its analytic derivatives.

    q_d1(t) = π/4 + π/6 sin(0.2π t), q_d2(t) = −π/3 + π/3 cos(0.2π t) [rad]: per-joint
    sinusoids of 0.1 Hz, the second shifted by a quarter period (cos = sin(· + π/2)).
    """
    from .sim.reference import SinusoidReference

    return SinusoidReference(offset=[math.pi / 4, -math.pi / 3],
                             amplitude=[math.pi / 6, math.pi / 3],
                             frequency=0.1, phase=[0.0, math.pi / 2])


#: Readings of Table I's arm: where each link's mass sits. ``tip`` is eq. 3's (the URDF).
ARM_READINGS = ("tip", "mid", "rod")


def two_link_model(reading: str = "tip", arm: TwoLinkArm = TABLE_I):
    """The paper's arm under one reading of Table I, as a Pinocchio model.

    * ``tip``: point masses at the link tips, exactly eq. 3 (``two_link.urdf``);
    * ``mid``: point masses at mid-link (centres of mass at l/2, no rotational inertia);
    * ``rod``: uniform slender rods (centres of mass at l/2, m l²/12 about them, about the
      joint axis).

    Table I gives masses and lengths only; eq. 3 implies the tip reading. The others are
    what a reader might simulate instead, for the reproduction study.
    """
    import pinocchio as pin

    from .exceptions import InvalidInputError
    from .model.loader import load_model

    if reading not in ARM_READINGS:
        raise InvalidInputError(f"reading must be one of {ARM_READINGS}; got {reading!r}")
    model = load_model(paper_urdf())
    if reading == "tip":
        return model
    for joint, (mass, length) in enumerate(((arm.m1, arm.l1), (arm.m2, arm.l2)), start=1):
        rotational = mass * length**2 / 12 if reading == "rod" else 0.0
        model.inertias[joint] = pin.Inertia(mass, np.array([length / 2, 0.0, 0.0]),
                                            np.diag([0.0, rotational, rotational]))
    return model
