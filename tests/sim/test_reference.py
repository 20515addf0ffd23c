"""The default reference's effort rule: its own torque within a share of the effort limits.

The load is checked against a pendulum's torque written by hand (τ = I q̈ − m g l cos q
+ b q̇ + f_c sign q̇), not against Pinocchio's inverse dynamics.
"""

from __future__ import annotations

import math
import warnings

import numpy as np
import pytest

import nftsmc_pin as nf
from nftsmc_pin.exceptions import InvalidInputError, ReferenceWarning
from nftsmc_pin.sim.reference import SinusoidReference, default_reference, reference_load
from tests._pendulum import INERTIA, MGL, PENDULUM


def pendulum(tmp_path, effort):
    path = tmp_path / "pendulum.urdf"
    path.write_text(PENDULUM.format(effort=effort))
    return nf.load_model(path)


def by_hand(reference, effort, samples=64):
    """max_t |I q̈ − m g l cos q + b q̇ + f_c sign q̇| / effort over one period (5 s)."""
    t = np.arange(samples) * (5.0 / samples)
    c = float(np.atleast_1d(reference.offset)[0])
    a = float(np.abs(np.atleast_1d(reference.amplitude)[0]))
    angle = 2 * math.pi * 0.2 * t + 0.0
    q, v = c + a * np.sin(angle), a * 2 * math.pi * 0.2 * np.cos(angle)
    acc = -a * (2 * math.pi * 0.2) ** 2 * np.sin(angle)
    tau = INERTIA * acc - MGL * np.cos(q) + 0.1 * v + 0.05 * np.sign(v)
    return np.abs(tau).max() / effort


def test_the_load_is_the_pendulums_torque_over_its_limit(tmp_path):
    model = pendulum(tmp_path, 10.0)
    reference = SinusoidReference(offset=0.3, amplitude=0.3, frequency=0.2)
    assert reference_load(model, reference)[0] == pytest.approx(by_hand(reference, 10.0),
                                                                rel=1e-9)


def test_a_reference_within_the_share_is_unchanged_and_silent(tmp_path):
    model = pendulum(tmp_path, 20.0)  # 4.9 N m of gravity: 0.25 of 20 N m
    with warnings.catch_warnings():
        warnings.simplefilter("error", ReferenceWarning)
        fitted = default_reference(model)
    assert fitted == default_reference(model, effort_share=None)
    assert fitted.offset[0] == 0.0 and fitted.amplitude[0] == 0.3


def test_too_much_gravity_moves_the_centre_toward_hanging(tmp_path):
    model = pendulum(tmp_path, 6.0)  # 4.9 N m at q = 0: 0.84 of 6 N m
    with pytest.warns(ReferenceWarning, match=r"moved for effort: .* took 0.8\d+ of the effort "
                                              r"limit of 'shoulder' \(more than 0.5\): centre "
                                              r"of 'shoulder' 0 -> -1.4"):
        fitted = default_reference(model)
    # the nine centres span the band's room, |c| <= 2 - 0.05 * 4 - 0.3 - 0.1 = 1.4 rad; only
    # its two ends are within the share, and the tie goes to the one listed first
    assert fitted.offset[0] == pytest.approx(-1.4) and fitted.amplitude[0] == 0.3
    loads = [by_hand(SinusoidReference(offset=c, amplitude=0.3, frequency=0.2), 6.0)
             for c in np.linspace(-1.4, 1.4, 9)]
    assert [load <= 0.5 for load in loads] == [True] + [False] * 7 + [True]
    assert by_hand(fitted, 6.0) == pytest.approx(reference_load(model, fitted)[0], rel=1e-9)
    assert by_hand(fitted, 6.0) <= 0.5


def test_a_joint_no_centre_holds_shrinks_to_rest(tmp_path):
    model = pendulum(tmp_path, 1.8)  # at rest at -1.4 rad: 4.9 cos(1.4) = 0.83 N m, 0.46
    with pytest.warns(ReferenceWarning, match=r"amplitude of 'shoulder' 0.3 -> 0.0\d+ "):
        fitted = default_reference(model)
    amplitude = float(np.abs(fitted.amplitude[0]))
    assert abs(fitted.offset[0]) == pytest.approx(1.4) and 0 < amplitude < 0.3
    assert by_hand(fitted, 1.8) <= 0.5 < by_hand(SinusoidReference(
        offset=fitted.offset, amplitude=amplitude / 0.8, frequency=0.2), 1.8)  # the last step


def test_what_even_rest_cannot_hold_keeps_its_amplitude_and_says_so(tmp_path):
    model = pendulum(tmp_path, 1.0)  # even at rest at -1.4 rad: 0.83 of 1 N m
    with pytest.warns(ReferenceWarning, match=r"cannot hold it under 0.5 of them"):
        fitted = default_reference(model)
    assert abs(fitted.offset[0]) == pytest.approx(1.4) and fitted.amplitude[0] == 0.3


def test_talos_left_arm_is_moved_inside_its_ranges_and_limits():
    model = nf.load_model(nf.example_robot_urdf("talos_left_arm"))
    before = reference_load(model, default_reference(model, effort_share=None))
    assert before[0] > 1.0  # its first joint's gravity alone is over its 22.3 N m
    with pytest.warns(ReferenceWarning, match="arm_left_2_joint"):
        fitted = default_reference(model)
    assert reference_load(model, fitted).max() <= 0.5
    q, _, _ = fitted.sample(model, np.linspace(0.0, 5.0, 501))
    width = model.upperPositionLimit - model.lowerPositionLimit
    assert np.all(q - 0.1 >= model.lowerPositionLimit + 0.05 * width - 1e-12)
    assert np.all(q + 0.1 <= model.upperPositionLimit - 0.05 * width + 1e-12)


def test_effort_share_must_be_positive(tmp_path):
    model = pendulum(tmp_path, 6.0)
    for bad in (0.0, -1.0, "half", math.nan):
        with pytest.raises(InvalidInputError, match="default_reference: effort_share"):
            default_reference(model, effort_share=bad)


def test_a_joint_without_a_range_keeps_its_neutral_centre(tmp_path):
    """Limits of ±1e11 are no range (continuous-like): the search does not move its centre
    (at 9e10 rad float64 could not hold a 0.3 rad sinusoid), and the warning says so."""
    path = tmp_path / "unbounded.urdf"
    path.write_text(PENDULUM.format(effort=6.0).replace('lower="-2" upper="2"',
                                                       'lower="-1e11" upper="1e11"'))
    with pytest.warns(ReferenceWarning, match="nothing moved .* cannot hold it under 0.5"):
        fitted = default_reference(nf.load_model(path))
    assert fitted.offset[0] == 0.0 and fitted.amplitude[0] == 0.3
