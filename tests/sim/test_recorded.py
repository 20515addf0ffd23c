"""RecordedReference: a recorded trajectory's spline, within its noise; CSV, scenario, CLI."""

from __future__ import annotations

import numpy as np
import pytest

import nftsmc_pin as nf
from nftsmc_pin.cli import main
from nftsmc_pin.exceptions import InvalidInputError
from nftsmc_pin.study.scenario import Scenario

W = 2 * np.pi * 0.4  # [rad/s]


def truth(t):
    """A known trajectory: q, v, a of two joints."""
    q = np.stack([0.3 * np.sin(W * t), 0.2 * np.cos(1.3 * t)], axis=1)
    v = np.stack([0.3 * W * np.cos(W * t), -0.26 * np.sin(1.3 * t)], axis=1)
    a = np.stack([-0.3 * W**2 * np.sin(W * t), -0.338 * np.cos(1.3 * t)], axis=1)
    return q, v, a


T = np.arange(0.0, 5.0 + 1e-9, 0.01)  # 100 Hz [s]


def test_clean_samples_are_interpolated_and_derived_exactly():
    reference = nf.RecordedReference(T, truth(T)[0])
    np.testing.assert_allclose(reference.displacement(T, 2)[0], truth(T)[0], atol=1e-12)
    t = np.linspace(0.0, 5.0, 4001)  # between the samples
    for ours, exact, tolerance in zip(reference.displacement(t, 2), truth(t),
                                      (1e-11, 1e-8, 1e-6), strict=True):
        np.testing.assert_allclose(ours, exact, atol=tolerance)


def test_noisy_samples_within_the_stated_noise():
    rng = np.random.default_rng(3)
    sigma = 1e-3  # [rad]
    noisy = truth(T)[0] + rng.normal(0.0, sigma, (len(T), 2))
    reference = nf.RecordedReference(T, noisy, noise=sigma)
    np.testing.assert_allclose(reference.residual(), sigma, rtol=1e-4)  # the discrepancy
    q, v, a = reference.displacement(T, 2)
    inner = slice(50, -50)  # half a second from the ends, where the natural spline bends
    exact = truth(T)
    assert np.sqrt(np.mean((q - exact[0]) ** 2)) < sigma / 2  # closer to the truth than the data
    assert np.abs(v - exact[1])[inner].max() < 0.01  # of 0.75 rad/s
    assert np.abs(a - exact[2])[inner].max() < 0.1  # of 1.9 rad/s²
    interpolated = nf.RecordedReference(T, noisy).displacement(T, 2)[2]
    assert np.abs(interpolated - exact[2])[inner].max() > 10  # what noise = 0 would give


def test_the_smoothing_spline_is_scipys_at_the_same_lambda():
    from scipy.interpolate import make_smoothing_spline

    from nftsmc_pin.sim.recorded import _smooth

    y = truth(T)[0][:, 0] + np.random.default_rng(5).normal(0.0, 1e-3, len(T))
    for lam in (1e-8, 1e-5, 1e-2):
        values, curvature = _smooth(T, y, lam)
        theirs = make_smoothing_spline(T, y, lam=lam)
        np.testing.assert_allclose(values, theirs(T), atol=1e-12)
        np.testing.assert_allclose(curvature, theirs(T, 2), atol=1e-8)


def piece_jumps(curve, order: int) -> np.ndarray:
    """Exactly at each inner breakpoint: the left piece's d^order minus the right piece's."""
    rate = curve.derivative(order) if order else curve
    h = np.diff(rate.x)[:-1]
    powers = h[None, :, None] ** np.arange(rate.c.shape[0] - 1, -1, -1)[:, None, None]
    return np.abs((rate.c[:, :-1] * powers).sum(axis=0) - rate.c[-1, 1:])


@pytest.mark.parametrize("noise", [0.0, 1e-3])
def test_q_v_a_consistent_and_a_continuous_between_samples(noise):
    rng = np.random.default_rng(4)
    noisy = truth(T)[0] + rng.normal(0.0, noise, (len(T), 2))
    reference = nf.RecordedReference(T, noisy, noise=noise)
    t = np.linspace(0.0, 5.0, 50001)
    step = t[1] - t[0]
    q, v, a = reference.displacement(t, 2)
    np.testing.assert_allclose(np.gradient(q, step, axis=0)[1:-1], v[1:-1], atol=1e-6)
    jerk = np.abs(reference.curve.derivative(3).c).max() if noise else 1.0
    np.testing.assert_allclose(np.gradient(v, step, axis=0)[1:-1], a[1:-1], atol=jerk * step)
    scale = np.abs(reference.curve.c).max()
    for order in (0, 1, 2):  # C2 at every sample: exact, piece against piece
        assert piece_jumps(reference.curve, order).max() < 1e-9 * max(scale, 1.0), order
    if noise:  # and the check sees a step: the cubic's jerk jumps at the samples
        assert piece_jumps(reference.curve, 3).max() > 1e-3


def test_outside_the_span_refused_or_held():
    reference = nf.RecordedReference(T + 1.0, truth(T)[0])
    with pytest.raises(InvalidInputError, match=r"t = 0 s is outside the recorded span "
                                                r"\[1, 6\] s: a run starts at t = 0: subtract "
                                                r"t_0 = 1 s"):
        reference.displacement(np.array([0.0, 1.0]), 2)
    with pytest.raises(InvalidInputError, match=r"t = 6.5 s.*shorter duration"):
        reference.displacement(np.array([6.5]), 2)
    held = nf.RecordedReference(T, truth(T)[0], outside="hold")
    q, v, a = held.displacement(np.array([-1.0, 7.0]), 2)
    np.testing.assert_allclose(q, truth(T)[0][[0, -1]], atol=1e-12)
    assert not v.any() and not a.any()
    with pytest.raises(InvalidInputError, match="outside must be one of refuse, hold"):
        nf.RecordedReference(T, truth(T)[0], outside="extrapolate")


@pytest.mark.parametrize(("kwargs", "message"), [
    ({"t": [0, 1, 2, 3, 4]}, "at least 6 times"),
    ({"t": np.r_[T[:10], T[9:]]}, r"increase strictly; t\[9\]"),
    ({"q": np.zeros((5, 2))}, f"{len(T)} rows"),
    ({"noise": -1e-3}, "noise must be >= 0"),
    ({"noise": [1e-3, 1e-3, 1e-3]}, "nv = 2 entries"),
])
def test_refusals_name_the_bad_input(kwargs, message):
    with pytest.raises(InvalidInputError, match=message):
        nf.RecordedReference(**{"t": T, "q": truth(T)[0], **kwargs})


@pytest.fixture(scope="module")
def run_csv(tmp_path_factory):
    """A run of the paper's arm and its table, as Result.to_csv writes it."""
    model = nf.load_model(nf.paper_urdf())
    result = nf.simulate(model, nf.ComputedTorque(model), nf.SinusoidReference(
        amplitude=[0.3, 0.2], frequency=0.5), [0.05, 0.0], [0.0, 0.0], 1.0, 1e-3)
    path = result.to_csv(tmp_path_factory.mktemp("run") / "result.csv")
    return result, path


def test_csv_round_trip_of_a_runs_table(run_csv, two_link_model):
    result, path = run_csv
    reference = nf.RecordedReference.from_csv(path, "q_ref")
    assert reference.joints == ["joint1", "joint2"]
    q_ref, v_ref, a_ref = reference.sample(two_link_model, result.t)
    np.testing.assert_allclose(q_ref, result.q_ref, atol=1e-12)
    np.testing.assert_allclose(v_ref, result.v_ref, atol=1e-7)  # the sinusoid's own
    sine = nf.SinusoidReference(amplitude=[0.3, 0.2], frequency=0.5)
    np.testing.assert_allclose(a_ref, sine.sample(two_link_model, result.t)[2], atol=1e-4)
    robot = nf.RecordedReference.from_csv(path)  # the robot's q, followed again
    np.testing.assert_allclose(robot.displacement(result.t, 2)[0], result.q, atol=1e-12)


def test_csv_refusals(run_csv, tmp_path):
    _, path = run_csv
    ur5 = nf.load_model(nf.example_robot_urdf("ur5"))
    with pytest.raises(InvalidInputError, match=r"2 joint column\(s\) but the model has nv = 6"):
        nf.RecordedReference.from_csv(path).sample(ur5, [0.0])
    text = path.read_text().splitlines()
    renamed = tmp_path / "renamed.csv"
    renamed.write_text("\n".join([text[0].replace("joint1", "elbow"), *text[1:]]))
    with pytest.raises(InvalidInputError, match=r"name the joints \['elbow', 'joint2'\]"):
        nf.RecordedReference.from_csv(renamed).sample(nf.load_model(nf.paper_urdf()), [0.0])
    cases = {"no_t.csv": "time,q.a\n0,1\n", "no_q.csv": "t,v.a\n0,1\n",
             "two_t.csv": "t,q.a,t\n0,1,0\n", "text.csv": "t,q.a\n0,1\n1,x\n",
             "short.csv": "t,v,q.a\n0,0,1\n1,0\n"}
    for name, (content, message) in zip(cases, [
            (cases["no_t.csv"], "no 't' column"), (cases["no_q.csv"], "no 'q.<joint>' column"),
            (cases["two_t.csv"], "names column 't' twice"),
            (cases["text.csv"], "row 3, column 'q.a': 'x' is not a number"),
            (cases["short.csv"], "row 3 has 2 cells; the header has 3")],
            strict=True):
        (tmp_path / name).write_text(content)
        with pytest.raises(InvalidInputError, match=message):
            nf.RecordedReference.from_csv(tmp_path / name)
    with pytest.raises(InvalidInputError, match="recorded trajectory file not found"):
        nf.RecordedReference.from_csv(tmp_path / "missing.csv")


def test_scenario_files_take_paths_relative_to_themselves(run_csv, tmp_path):
    _, path = run_csv
    (tmp_path / "data").mkdir()
    (tmp_path / "data" / "run.csv").write_bytes(path.read_bytes())
    toml = tmp_path / "scenario.toml"
    toml.write_text(f'urdf = "{nf.paper_urdf()}"\nduration = 0.5\ncontroller = "computed_torque"'
                    '\n[reference]\nkind = "recorded"\nfile = "data/run.csv"\ncolumn = "q_ref"\n')
    result = Scenario.from_toml(toml).run()
    assert result.q_ref.shape == (500, 2)
    toml.write_text(f'urdf = "{nf.paper_urdf()}"\nduration = 0.5\n[reference]\n'
                    'kind = "waypoints"\ntimes = [0, 0.25, 0.5]\n'
                    'points = [[0, 0], [0.2, -0.1], [0, 0]]\njoints = ["joint1", "joint2"]\n')
    model = nf.load_model(nf.paper_urdf())
    reference = Scenario.from_toml(toml).make_reference(model)
    np.testing.assert_allclose(reference.at(model, 0.25)[0], [0.2, -0.1], atol=1e-12)


@pytest.mark.parametrize(("reference", "message"), [
    ({"kind": "recorded"}, "needs file = a CSV file"),
    ({"kind": "waypoints", "times": [0, 1]}, "needs times = .* and points"),
    ({"kind": "waypoints", "times": [0, 1], "points": "0,0;x,1"}, "rows of numbers"),
    ({"kind": "waypoints", "times": [0, 1], "points": [[0, 0], [1, 1]], "speed": 1},
     "bad \\[reference\\] keys for kind 'waypoints'"),
    ({"kind": "recorded", "file": 5}, "file must be a string"),
])
def test_scenario_refusals(reference, message):
    with pytest.raises(InvalidInputError, match=message):
        Scenario(urdf=str(nf.paper_urdf()), reference=reference).make_reference()


def test_the_command_line_runs_waypoints_then_follows_its_own_record(tmp_path, capsys):
    first = ["simulate", "--urdf", str(nf.paper_urdf()), "--duration", "0.5", "--no-figures",
             "--controller", "computed_torque",
             "--quiet", "--reference", "kind=waypoints", "--reference", "times=0,0.25,0.5",
             "--reference", "points=0,0;0.2,-0.1;0,0", "--out", str(tmp_path / "wp")]
    assert main(first) == 0
    second = ["simulate", "--urdf", str(nf.paper_urdf()), "--duration", "0.5", "--no-figures",
              "--controller", "computed_torque",
              "--quiet", "--reference", "kind=recorded", "--reference",
              f"file={tmp_path / 'wp' / 'result.csv'}", "--reference", "column=q_ref",
              "--out", str(tmp_path / "rec")]
    assert main(second) == 0
    a, b = (nf.read_csv(tmp_path / name / "result.csv") for name in ("wp", "rec"))
    np.testing.assert_allclose(b["q_ref"], a["q_ref"], atol=1e-12)
    assert main([*second[:-2], "--duration", "0.6", "--out", str(tmp_path / "long")]) == 2
    assert "outside the recorded span" in capsys.readouterr().err


def test_a_noise_no_smoothing_reaches_is_refused_naming_the_most_the_data_allows():
    q = truth(T)[0]
    line = np.polyval(np.polyfit(T, q[:, 0], 1), T)  # the least-squares line, independently
    most = np.sqrt(np.mean((q[:, 0] - line) ** 2))
    with pytest.raises(InvalidInputError, match=(
            rf"joint column 0: noise 1 rad is more than this recording allows: its RMS about "
            rf"its best straight line is {most:.6g} rad")):
        nf.RecordedReference(T, q, noise=1.0)
    reference = nf.RecordedReference(T, q[:, :1], noise=0.9 * most)  # below it: reached
    np.testing.assert_allclose(reference.residual(), 0.9 * most, rtol=1e-4)


def test_a_log_larger_than_a_text_files_cap_loads(tmp_path):
    """A minute of a 6-dof run at 1 kHz is ~50 MB: more than 16 MiB is read, row by row."""
    t = np.arange(20001) * 1e-3
    filler = ",".join(["0.12345678901234567"] * 44)  # Result.to_csv's other columns
    path = tmp_path / "log.csv"
    rows = (f"{s!r},{float(np.sin(s))!r},{filler}" for s in t.tolist())
    path.write_text("\n".join(["t,q.a," + ",".join(f"x{i}" for i in range(44)), *rows]) + "\n")
    assert path.stat().st_size > 16 * 2**20
    reference = nf.RecordedReference.from_csv(path)
    np.testing.assert_allclose(reference.displacement(t[::1000], 1)[0][:, 0],
                               np.sin(t[::1000]), atol=1e-12)


def test_a_continuous_joints_cos_sin_pair_is_read_as_its_unwrapped_angle(tmp_path):
    t = np.linspace(0.0, 3.0, 31)
    angle = 2.0 * t  # up to 6 rad: across ±π
    rows = [f"{s!r},{float(np.cos(a))!r},{float(np.sin(a))!r},{0.1 * s!r},{0.2 * s!r}"
            for s, a in zip(t.tolist(), angle.tolist(), strict=True)]
    path = tmp_path / "wheel.csv"
    path.write_text("\n".join(["t, q.wheel.0, q.wheel.1, q.arm.1, q.arm.2", *rows]))
    reference = nf.RecordedReference.from_csv(path)
    assert reference.joints == ["wheel", "arm.1", "arm.2"]  # a lone '.1' is a joint's name
    np.testing.assert_allclose(reference.q[:, 0], angle, atol=1e-12)
    np.testing.assert_allclose(reference.q[:, 2], 0.2 * t, atol=1e-15)


def test_from_csv_refuses_what_the_file_gives(run_csv):
    with pytest.raises(InvalidInputError, match="the file gives t, q and the joint names; "
                                                "drop joints"):
        nf.RecordedReference.from_csv(run_csv[1], joints=["a", "b"])


def test_the_home_folder_is_expanded_in_the_api_and_scenario_files(run_csv, tmp_path,
                                                                   monkeypatch):
    monkeypatch.setenv("HOME", str(tmp_path))
    (tmp_path / "rec.csv").write_bytes(run_csv[1].read_bytes())
    assert nf.RecordedReference.from_csv("~/rec.csv").joints == ["joint1", "joint2"]
    scenario = Scenario.from_dict({"urdf": str(nf.paper_urdf()), "reference": {
        "kind": "recorded", "file": "~/rec.csv"}}, base=tmp_path / "elsewhere")
    assert scenario.reference["file"] == str((tmp_path / "rec.csv").resolve())
    assert scenario.make_reference().joints == ["joint1", "joint2"]


def test_a_scenario_fits_a_recording_once_per_content(run_csv, tmp_path):
    path = tmp_path / "rec.csv"
    path.write_bytes(run_csv[1].read_bytes())
    scenario = Scenario(urdf=str(nf.paper_urdf()), reference={
        "kind": "recorded", "file": str(path), "noise": 1e-3})
    first = scenario.make_reference()
    assert scenario.make_reference() is first  # the same content: not read and fitted again
    text = path.read_text().splitlines()
    cells = text[200].split(",")
    cells[text[0].split(",").index("q.joint1")] = "0.25"
    path.write_text("\n".join([*text[:200], ",".join(cells), *text[201:]]))
    again = scenario.make_reference()
    assert again is not first and again.q[199, 0] == 0.25


def test_waypoints_from_a_file_and_key_clashes(run_csv):
    model = nf.load_model(nf.paper_urdf())
    spec = {"kind": "waypoints", "file": str(run_csv[1]), "column": "q_ref"}
    reference = Scenario(urdf=str(nf.paper_urdf()), reference=spec).make_reference(model)
    assert isinstance(reference, nf.WaypointReference)
    assert reference.joints == ["joint1", "joint2"] and len(reference.times) == 1000
    for kind, key, value in (("waypoints", "joints", ["a", "b"]), ("waypoints", "times", [0, 1]),
                             ("recorded", "joints", ["a", "b"])):
        with pytest.raises(InvalidInputError, match=rf"\[reference\] file = gives the times, "
                                                    rf"the positions and the joint names; "
                                                    rf"drop {key}"):
            Scenario(urdf=str(nf.paper_urdf()), reference={
                **spec, "kind": kind, key: value}).make_reference(model)


def test_a_run_on_continuous_joints_is_followed_again_from_its_table(tmp_path):
    model = nf.load_model(nf.example_robot_urdf("double_pendulum"))  # nq = 4, nv = 2
    sine = nf.SinusoidReference(amplitude=[2.0, 1.0], frequency=0.5, offset=[2.5, 0.0])
    result = nf.simulate(model, nf.ComputedTorque(model), sine, [np.cos(2.5), np.sin(2.5),
                         1.0, 0.0], [0.0, 0.0], 0.5, 1e-3)  # joint1 up to 4.5 rad: past π
    again = nf.RecordedReference.from_csv(result.to_csv(tmp_path / "run.csv"), "q_ref")
    assert again.joints == ["joint1", "joint2"]
    q_ref, v_ref, _ = again.sample(model, result.t)
    np.testing.assert_allclose(q_ref, result.q_ref, atol=1e-12)
    np.testing.assert_allclose(v_ref, result.v_ref, atol=1e-8)


def test_the_command_line_takes_waypoint_velocities_and_joint_names(tmp_path, capsys):
    args = ["simulate", "--urdf", str(nf.paper_urdf()), "--duration", "0.5", "--no-figures",
            "--controller", "computed_torque", "--quiet", "--reference", "kind=waypoints",
            "--reference", "times=0,0.25,0.5", "--reference", "points=0,0;0.2,-0.1;0,0",
            "--reference", "velocities=0,0;0.3,0.1;0,0", "--reference", "max_velocity=5"]
    assert main([*args, "--reference", "joints=joint1,joint2", "--out", str(tmp_path / "a")]) == 0
    run = nf.read_csv(tmp_path / "a" / "result.csv")
    k = int(np.argmin(np.abs(run["t"] - 0.25)))
    np.testing.assert_allclose(run["q_ref"][k], [0.2, -0.1], atol=1e-12)
    np.testing.assert_allclose(run["v_ref"][k], [0.3, 0.1], atol=1e-12)
    assert main([*args, "--reference", "joints=elbow,joint2", "--out", str(tmp_path / "b")]) == 2
    assert "name the joints ['elbow', 'joint2']" in capsys.readouterr().err
