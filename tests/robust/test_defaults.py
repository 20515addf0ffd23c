"""Gains that suit the robot: a law built without gains gets the robust design's for its model."""

from __future__ import annotations

import copy
import pickle
import warnings

import numpy as np
import pinocchio as pin
import pytest

import nftsmc_pin as nf
from nftsmc_pin import paper
from nftsmc_pin.controllers import suited
from nftsmc_pin.controllers.registry import law_class
from nftsmc_pin.robust import Uncertainty, defaults, design
from nftsmc_pin.robust.defaults import default_budget, suited_design
from nftsmc_pin.robust.fit import fits, peak_ratio
from nftsmc_pin.sim.reference import default_reference


@pytest.fixture(scope="module")
def ur5():
    return nf.load_model(nf.example_robot_urdf("ur5"))


@pytest.mark.parametrize("law", ["nftsmc", "smc", "tsmc"])
def test_a_law_without_gains_gets_the_design_for_its_robot(ur5, law):
    controller = law_class(law)(ur5)
    assert controller.gains_source == suited.DESIGNED
    expected = suited_design(ur5, law).gains
    for name, value in expected.items():
        assert np.array_equal(np.asarray(controller.gains[name]), np.asarray(value)), name
    # not the paper's 2-link gains, and the design's peak torque fits the URDF's limits
    assert not np.allclose(np.asarray(controller.gains["K"]), law_class(law).FIXED_GAINS["K"])
    assert fits(suited_design(ur5, law))
    if law == "nftsmc":  # its exact sign smoothed inside the band its guarantee states
        found = suited_design(ur5, law)
        assert np.array_equal(controller.gains["phi"], found.guarantee.s_ultimate)
        assert found.guarantee.held or not any("sampled-data" in x for x in found.guarantee.lost)


def test_default_gains_are_remembered_per_model_content(ur5):
    first = suited_design(ur5, "smc")
    assert suited_design(ur5.copy(), "smc") is first  # same content, same design
    heavier = nf.add_payload(ur5, 1.0)
    assert suited_design(heavier, "smc") is not first


def test_given_gains_win_and_partial_gains_take_the_fixed_defaults(ur5):
    given = nf.SMC(ur5, lam=2.0, K=3.0, phi=0.1)
    assert given.gains_source == suited.GIVEN
    partial = nf.SMC(ur5, K=3.0)
    assert partial.gains_source == suited.PARTLY_GIVEN
    assert np.allclose(partial.gains["lam"], 1.0) and np.allclose(partial.gains["phi"], 0.006)
    assert np.allclose(nf.ComputedTorque(ur5).gains["kp"], 100.0)


def test_a_boundary_layer_given_alone_keeps_the_designed_gains(ur5):
    """NFTSMC's optional phi is no surface gain: given alone, the others are the robot's."""
    designed, layered = nf.NFTSMC(ur5), nf.NFTSMC(ur5, phi=0.01)
    assert layered.gains_source == f"{suited.DESIGNED}, phi given"
    assert np.allclose(layered.gains["phi"], 0.01)
    for name, value in designed.gains.items():
        if name != "phi":
            assert np.array_equal(value, layered.gains[name]), name  # not the paper's 2-link
    assert nf.NFTSMC(ur5, phi=0.01, K=1.0).gains_source == suited.PARTLY_GIVEN


def test_the_paper_gains_are_one_name_away():
    model = nf.load_model(nf.paper_urdf())
    ctrl = nf.NFTSMC(model, **paper.NFTSMC_GAINS)
    assert ctrl.gains_source == suited.GIVEN and ctrl.gains["j"] == 2


def _ball_joint_model(name: str = "a ball joint") -> pin.Model:
    """One body on a spherical joint: a model the design does not take."""
    model = pin.Model()
    ball = model.addJoint(0, pin.JointModelSpherical(), pin.SE3.Identity(), "ball")
    model.appendBodyToJoint(ball, pin.Inertia.FromBox(1.0, 0.1, 0.2, 0.3), pin.SE3.Identity())
    model.name = name
    return model


def test_a_model_the_design_cannot_take_warns_and_uses_the_fixed_defaults():
    with pytest.warns(nf.DefaultGainsWarning, match="neither a vector-space nor a continuous"):
        ctrl = nf.SMC(_ball_joint_model())
    assert ctrl.gains_source == suited.FIXED and np.allclose(ctrl.gains["K"], 10.0)


def test_continuous_joints_get_the_gains_of_their_revolute_twin():
    """The continuous double pendulum is designed for; its revolute twin (a file whose joints
    have no range, lower = upper = 0) gives the same gains, found sampling q itself."""
    continuous = nf.load_model(nf.example_robot_urdf("double_pendulum"))
    revolute = nf.load_model(nf.example_robot_urdf("double_pendulum_revolute"))
    with warnings.catch_warnings():
        warnings.simplefilter("error", nf.DefaultGainsWarning)
        laws = [nf.SMC(continuous), nf.SMC(revolute)]
    assert [law.gains_source for law in laws] == [suited.DESIGNED] * 2
    for name in ("lam", "K", "phi"):
        assert np.allclose(laws[0].gains[name], laws[1].gains[name], rtol=1e-9, atol=0), name
    assert not np.allclose(laws[0].gains["K"], 10.0)  # not the fixed defaults


@pytest.mark.slow
def test_kinova_with_its_continuous_joints_gets_designed_gains():
    """SMC alone (3 s): NFTSMC and TSMC take the same path (benchmarks/any_urdf.py runs all)."""
    law = "smc"
    model = nf.load_model(nf.example_robot_urdf("kinova"))  # joints 1, 4, 6 continuous
    with warnings.catch_warnings():
        warnings.simplefilter("error", nf.DefaultGainsWarning)
        controller = law_class(law)(model)
    assert controller.gains_source == suited.DESIGNED
    found = suited_design(model, law)
    assert fits(found) and np.isfinite(found.guarantee.q_low).all()


def test_limits_no_design_fits_give_the_nominal_design_with_a_warning(two_link_model):
    """Limits below the nominal plant's own needs: the robot's design, said; not the paper's."""
    weak = two_link_model.copy()
    weak.effortLimit[:] = 0.5  # [N m]: below what the default run's gravity alone asks
    with pytest.warns(nf.DefaultGainsWarning, match="guarantee does not hold") as caught:
        ctrl = nf.SMC(weak)
    said = [w for w in caught if issubclass(w.category, nf.DefaultGainsWarning)]
    message = str(said[0].message)  # (the default reference says it was moved for effort)
    assert message.startswith("SMC: the smc gains designed for") and "nominal plant" in message
    assert "times the effort limits" in message
    assert said[0].filename == __file__  # said at the line that built the law
    assert ctrl.gains_source == suited.DESIGNED
    assert not np.allclose(ctrl.gains["K"], nf.SMC.FIXED_GAINS["K"])
    found = suited_design(weak, "smc")
    assert found.info["beyond_limits"] > 1.0
    assert found.info["fit"]["share"] == 0.0
    # the nominal plant's own design: its budget is the nominal plant
    assert found.budget.mass_scale == (1.0, 1.0) and not np.any(found.budget.disturbance)


def test_copies_and_pickles_keep_the_source(ur5):
    ctrl = nf.TSMC(ur5)
    for other in (copy.deepcopy(ctrl), pickle.loads(pickle.dumps(ctrl))):
        assert other.gains_source == ctrl.gains_source
    assert pickle.loads(pickle.dumps(suited.DEFAULT)) is suited.DEFAULT


def test_default_budget_reads_the_urdf(ur5):
    budget = default_budget(ur5)
    assert budget.mass_scale == (0.9, 1.1)
    # 1 % of the effort limits, but wrist 3 (0.28 N m on 0.017 kg m^2) at 5 rad/s^2
    assert np.allclose(budget.disturbance[:5], 0.01 * ur5.effortLimit[:5])
    assert budget.disturbance[5] < 0.01 * ur5.effortLimit[5]
    assert budget.initial_error == pytest.approx(0.1)


def test_the_default_unknown_torque_is_capped_by_each_joints_inertia():
    """SO-100: 1 % of its 35 N m on a 2.2e-5 kg m^2 jaw would be 1.6e4 rad/s^2."""
    import pinocchio as pin

    from nftsmc_pin.robust.defaults import ACCELERATION

    so100 = nf.load_model(nf.example_robot_urdf("so100"))
    budget = default_budget(so100)
    q0 = default_reference(so100).sample(so100, np.zeros(1))[0][0]
    inertia = np.diag(pin.crba(so100, so100.createData(), q0))
    assert np.all(budget.disturbance <= ACCELERATION * inertia * (1 + 1e-12))
    assert np.all(budget.disturbance < 0.01 * so100.effortLimit)  # every joint capped
    assert np.allclose(budget.disturbance, ACCELERATION * inertia)


def test_fit_limits_brings_the_peak_torque_within_the_limits(ur5):
    budget = Uncertainty(mass_scale=(0.9, 1.1), payload=(0.0, 2.0))
    plain = design(ur5, "smc", budget, dt=1e-3, n_states=300, n_interior=2)
    assert not fits(plain)  # the unfitted design asks more than the URDF allows
    fitted = design(ur5, "smc", budget, dt=1e-3, n_states=300, n_interior=2, fit_limits=True)
    assert fits(fitted) and peak_ratio(fitted) <= 1.0
    fit = fitted.info["fit"]
    assert fit["changed"] and 0 < fit["share"] <= 1
    if fit["share"] < 1:  # the share is stated in kilograms of the payload
        assert "kg of the 2 kg payload" in fit["covers"]
        assert any(line.startswith("budget:") for line in fitted.guarantee.lost)
        assert fitted.budget.payload[1] == pytest.approx(2.0 * fit["share"])


def test_scaled_budget_shrinks_towards_the_nominal_plant():
    budget = Uncertainty(mass_scale=(0.8, 1.2), payload=(0.0, 2.0), viscous=(0.0, 1.0),
                         disturbance=[1.0, 2.0], initial_error=0.1)
    half = budget.scaled(0.5)
    assert half.mass_scale == (0.9, 1.1) and half.payload == (0.0, 1.0)
    assert half.viscous == (0.0, 0.5) and np.allclose(half.disturbance, [0.5, 1.0])
    assert half.initial_error == pytest.approx(0.1)
    with pytest.raises(nf.BudgetError, match="fraction"):
        budget.scaled(1.5)


def test_the_default_run_converges_with_default_gains(ur5):
    """UR5, every designed law, its default gains, the default reference: within 1e-3 rad."""
    reference = default_reference(ur5)
    q0 = reference.sample(ur5, np.array([0.0]))[0][0] + 0.1
    v0 = reference.sample(ur5, np.array([0.0]))[1][0]
    effort = ur5.effortLimit
    for law in ("nftsmc", "smc", "tsmc"):
        with warnings.catch_warnings():
            warnings.simplefilter("error", nf.DiscretizationWarning)
            run = nf.simulate(ur5, law_class(law)(ur5), reference, q0, v0, 5.0, 1e-3)
        last = run.t >= run.t[-1] - 1.0
        # NFTSMC's default gains smooth its exact sign inside the sampled band (2026-12-21:
        # 2.7e-4 rad on the UR5's default run with the exact sign's chatter, 3.5e-6 without)
        assert np.abs(run.e[last]).max() < (1e-4 if law == "nftsmc" else 1e-3), law
        assert (np.abs(run.tau) <= effort + 1e-9).all(), law


def test_the_laws_feed_forward_the_urdf_joint_dynamics(ur5):
    damped = ur5.copy()
    damped.damping[:] = 2.0
    damped.friction[:] = 1.0
    q, v = np.full(6, 0.3), np.full(6, -0.2)
    q_ref, v_ref, a_ref = np.zeros(6), np.full(6, 0.1), np.zeros(6)
    gains = {"lam": 5.0, "K": 20.0, "phi": 0.05}
    on = nf.SMC(damped, **gains).compute(q, v, q_ref, v_ref, a_ref)
    off = nf.SMC(damped, **gains, joint_dynamics=False).compute(q, v, q_ref, v_ref, a_ref)
    # at the velocity the surface asks for: v_r = v_ref - lam e, e = q - q_ref
    v_r = v_ref - 5.0 * (q - q_ref)
    assert np.allclose(on - off, 2.0 * v_r + 1.0 * np.tanh(v_r / 1e-3), atol=1e-12)
    # and it is what makes a damped UR5 track: the same run with and without it
    reference = default_reference(damped)
    q0 = reference.sample(damped, np.array([0.0]))[0][0] + 0.1
    v0 = reference.sample(damped, np.array([0.0]))[1][0]
    errors = {}
    for flag in (True, False):
        run = nf.simulate(damped, nf.SMC(damped, **gains, joint_dynamics=flag), reference,
                          q0, v0, 3.0, 1e-3)
        errors[flag] = np.abs(run.e[run.t >= 2.0]).max()
    assert errors[True] < 1e-4 < errors[False]


def test_the_batched_simulator_feeds_forward_the_same_torque(ur5):
    from nftsmc_pin.sim.batched import simulate_batch

    damped = ur5.copy()
    damped.damping[:] = 2.0
    damped.friction[:] = 1.0
    reference = default_reference(damped)
    q0 = reference.sample(damped, np.array([0.0]))[0][0] + 0.1
    v0 = reference.sample(damped, np.array([0.0]))[1][0]
    controller = nf.SMC(damped, lam=5.0, K=20.0, phi=0.05)
    serial = nf.simulate(damped, controller, reference, q0, v0, 0.5, 1e-3)
    batched = simulate_batch(damped, nf.SMC(damped, lam=5.0, K=20.0, phi=0.05), reference,
                             [q0], [v0], 0.5, 1e-3)[0]
    assert np.allclose(batched.tau, serial.tau, atol=1e-9)
    assert np.allclose(batched.q, serial.q, atol=1e-9)


def test_joint_dynamics_must_be_a_bool(ur5):
    with pytest.raises(nf.InvalidInputError, match="joint_dynamics must be True or False"):
        nf.SMC(ur5, joint_dynamics="yes")


def test_the_default_gains_follow_the_runs_period(ur5):
    from nftsmc_pin.controllers.registry import make_controller

    at_1ms = make_controller("smc", ur5, {}, dt=1e-3)
    at_2ms = make_controller("smc", ur5, {}, dt=2e-3)
    assert at_2ms.gains_source == suited.DESIGNED
    # the boundary layer is designed for its period: dt K / phi = 0.95 * 0.9 at both
    assert at_1ms.sampling_ratio(1e-3) == pytest.approx(0.855, rel=0.02)
    assert at_2ms.sampling_ratio(2e-3) == pytest.approx(0.855, rel=0.02)
    assert not np.allclose(at_1ms.gains["phi"], at_2ms.gains["phi"])


def test_a_law_without_the_feed_forward_is_designed_for_all_the_urdf_friction(ur5):
    damped = ur5.copy()
    damped.damping[:] = 1.0
    budget_on, budget_off = default_budget(damped), default_budget(damped, joint_dynamics=False)
    assert budget_on.viscous == [(0.0, pytest.approx(0.1))] * 6
    assert budget_off.viscous == [(0.0, 1.0)] * 6
    on, off = nf.SMC(damped), nf.SMC(damped, joint_dynamics=False)
    assert off.gains_source == on.gains_source == suited.DESIGNED
    # the whole friction to beat: larger switching gains, on the wrists most
    assert np.asarray(off.gains["K"]).sum() > 1.3 * np.asarray(on.gains["K"]).sum()
    assert np.asarray(off.gains["K"])[-1] > 1.5 * np.asarray(on.gains["K"])[-1]


def test_a_failed_default_design_is_tried_once(monkeypatch):
    from nftsmc_pin.robust import defaults

    model = _ball_joint_model()  # a joint the design does not take
    calls = []
    original = defaults._design
    monkeypatch.setattr(defaults, "_design",
                        lambda *a: calls.append(a) or original(*a))
    model.name = "a-fresh-model-for-this-test"  # a content the cache has not seen
    for _ in range(3):
        with pytest.warns(nf.DefaultGainsWarning):
            nf.SMC(model)
    assert len(calls) == 1


def test_joint_dynamics_is_not_a_gain():
    from nftsmc_pin.controllers.registry import gain_names

    assert "joint_dynamics" not in gain_names(nf.SMC)
    assert gain_names(nf.SMC) == ["lam", "K", "phi", "torque_limit"]


# -- every law's default run on real arms: the checks of docs/any_urdf.md ----------------------
# Slow (a design each). Reduced by default (two arms); ``--full-size`` runs five arms of the
# table, the SO-101 and Kinova (continuous joints); ``benchmarks/any_urdf.py --all`` runs every
# named arm from the command line.

PANDA_LOCKS = ["panda_finger_joint1", "panda_finger_joint2"]
#: (robot, locked joints, laws that pass every check with their default gains)
ARMS = [
    ("paper", None, ("nftsmc", "smc", "tsmc", "computed_torque")),
    ("ur3", None, ("nftsmc", "smc", "tsmc", "computed_torque")),
    ("ur10", None, ("nftsmc", "smc", "tsmc", "computed_torque")),
    ("panda", PANDA_LOCKS, ("nftsmc", "smc", "tsmc", "computed_torque")),
    ("so100", None, ("nftsmc", "smc", "tsmc", "computed_torque")),
    ("so101", None, ("nftsmc", "smc", "tsmc", "computed_torque")),
    ("kinova", None, ("nftsmc", "smc", "tsmc", "computed_torque")),
]
REDUCED = ("paper", "so100")


def default_run(model, law):
    """The command line's default run: the inside reference, 0.1 rad off, 5 s at 1 kHz."""
    reference = nf.default_reference(model)
    q_ref, v_ref, _ = reference.sample(model, np.array([0.0]))
    with warnings.catch_warnings():
        warnings.simplefilter("error", nf.DefaultGainsWarning)
        controller = law_class(law)(model)
    return nf.simulate(model, controller, reference, q_ref[0] + 0.1, v_ref[0], 5.0, 1e-3)


@pytest.mark.slow
def test_the_default_run_passes_every_check(full_size):
    for robot, locks, laws in ARMS if full_size else [a for a in ARMS if a[0] in REDUCED]:
        path = nf.paper_urdf() if robot == "paper" else nf.example_robot_urdf(robot)
        model = nf.load_model(path, lock_joints=locks)
        effort = np.where(model.effortLimit > 0, model.effortLimit, np.inf)
        lower, upper = model.lowerPositionLimit, model.upperPositionLimit
        for law in laws:
            run = default_run(model, law)
            last = run.t >= run.t[-1] - 1.0
            assert np.abs(run.e[last]).max() <= 1e-3, (robot, law)
            assert (np.abs(run.tau) <= effort + 1e-9).all(), (robot, law)
            inside = (run.q_ref >= lower - 1e-9) & (run.q_ref <= upper + 1e-9)
            assert inside.all(), (robot, law)


def test_the_study_design_key_tells_two_recordings_of_one_length_and_ends_apart():
    from nftsmc_pin.robust.defaults import content_key

    t = np.arange(1001) * 0.01
    a = np.c_[np.sin(t), np.cos(t)]
    b = a.copy()
    b[500] += 0.3
    c = a.copy()
    c[500, 0] += 1e-12  # below repr's 8 digits
    first, second, third = (nf.RecordedReference(t, q) for q in (a, b, c))
    assert repr(first) == repr(second)  # what the key was: numpy abbreviates long arrays
    keys = {content_key({"reference": r, "duration": 2.0}) for r in (first, second, third)}
    assert len(keys) == 3
    assert content_key(nf.RecordedReference(t, a.copy())) == content_key(first)
    waypoints = nf.WaypointReference([0, 1, 2], [[0, 0], [0.5, 0.1], [0, 0]])
    moved = nf.WaypointReference([0, 1, 2], [[0, 0], [0.5, 0.1 + 1e-12], [0, 0]])
    assert content_key(waypoints) != content_key(moved)


def test_the_default_fit_keeps_a_faster_surface_only_if_it_covers_enough(monkeypatch):
    """Fits of the nominal plant alone (share 0) lose to a slower surface covering more."""
    from types import SimpleNamespace

    def made(share, fits=True):
        return SimpleNamespace(info={"fit": {"share": share}}, guarantee=SimpleNamespace(
            peak_torque=np.array([1.0 if fits else 3.0]), effort_limit=np.array([2.0])))

    def fit(fast, slow):
        tried = []

        def design(model, law, budget, **options):
            tried.append("fast" if "fit_choices" in options else "slow")
            return fast if tried[-1] == "fast" else slow

        monkeypatch.setattr(defaults, "design", design)
        found = defaults._default_fit(None, "smc", None, {})
        return ("fast" if found is fast else "slow"), tried

    assert fit(made(0.06), made(1.0)) == ("fast", ["fast"])  # enough: no slower design
    assert fit(made(0.0), made(1.0)) == ("slow", ["fast", "slow"])
    assert fit(made(0.01), made(0.005)) == ("fast", ["fast", "slow"])  # the larger share
    assert fit(made(0.5, fits=False), made(0.2)) == ("slow", ["fast", "slow"])
    assert fit(made(0.5, fits=False), made(0.2, fits=False))[0] == "fast"
