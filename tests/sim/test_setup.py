"""The run core: one setup for our loop, the batched loop and MuJoCo's, so that they agree.

* on a robot whose URDF declares joint damping and friction, run with friction of its own
  (smoothing 0.05), the three plants give the same table: serial and batched to 1e-9,
  MuJoCo to 1e-6 (one friction law, one smoothing, for all three);
* every engine writes the same ``Result.settings``;
* the batched loop samples references with the setup's checks and checks its memory.
"""

from __future__ import annotations

import re
import warnings
from pathlib import Path

import numpy as np
import pytest

import nftsmc_pin as nf
from nftsmc_pin.exceptions import EngineNotice, InsufficientMemoryError, InvalidInputError
from nftsmc_pin.sim import setup as run_core
from nftsmc_pin.sim.batched import simulate_batch
from nftsmc_pin.sim.setup import RunSetup
from nftsmc_pin.study import Study, monte_carlo
from nftsmc_pin.study.scenario import Scenario

pytest.importorskip("mujoco")

METRICS = re.compile(r"(iae|ise|itae|effort|peak_torque|rms_torque|torque_variation)_\d+$")


@pytest.fixture(scope="module")
def damped_arm(tmp_path_factory) -> Path:
    """The paper's arm with URDF joint dynamics (damping and Coulomb friction)."""
    text = nf.paper_urdf().read_text()
    count = text.count("</joint>")
    assert count >= 2
    text = text.replace("</joint>", '  <dynamics damping="0.4" friction="0.3"/>\n  </joint>')
    path = tmp_path_factory.mktemp("damped") / "damped.urdf"
    path.write_text(text)
    model = nf.load_model(path)
    assert (np.asarray(model.damping) == 0.4).all() and (np.asarray(model.friction) == 0.3).all()
    return path


def friction_study(urdf: Path, plant_engine: str = "pinocchio") -> Study:
    scenario = Scenario(urdf=str(urdf), duration=1.0, controller="nftsmc",
                        friction={"viscous": 0.2, "coulomb": 0.5, "smoothing": 0.05},
                        disturbance={"sine_frequency": 1.0}, plant_engine=plant_engine)
    return Study(scenario, {"initial_error": (-0.1, 0.1), "disturbance.sine": (0.0, 1.0)})


def columns(table) -> dict:
    values = {}
    for row in table.rows:
        assert row["status"] == "ok", row.get("error")
        for key, value in row.items():
            if METRICS.match(key):
                values[(row["sample"], row["controller"], key)] = value
    return values


def assert_tables_agree(a, b, rtol):
    ca, cb = columns(a), columns(b)
    assert ca.keys() == cb.keys() and ca
    worst = max(abs(ca[k] - cb[k]) / max(abs(cb[k]), 1e-12) for k in ca)
    assert worst <= rtol, worst


def test_the_three_plants_agree_with_urdf_friction_and_a_runs_own(damped_arm):
    controllers = ["nftsmc", "smc"]
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", EngineNotice)
        serial = monte_carlo(friction_study(damped_arm), controllers, n=3, seed=4)
        batched = monte_carlo(friction_study(damped_arm), controllers, n=3, seed=4,
                              engine="batched")
        mujoco = monte_carlo(friction_study(damped_arm, "mujoco"), controllers, n=3, seed=4)
    assert_tables_agree(batched, serial, 1e-9)
    assert_tables_agree(mujoco, serial, 1e-6)


def test_the_urdf_coulomb_friction_takes_the_runs_smoothing_on_every_plant(damped_arm):
    """One law: the URDF's F_c with the run's v_s (0.05), not 1e-3, on our plant and MuJoCo's."""
    model = nf.load_model(damped_arm)
    plant = nf.MujocoPlant(damped_arm)
    friction = nf.Friction(viscous=0.2, coulomb=0.5, smoothing=0.05)
    ours = RunSetup(model, None, None, [0.1, 0.0], [1.0, -1.0], 0.1, 1e-3, friction=friction)
    theirs = RunSetup(plant, None, None, [0.1, 0.0], [1.0, -1.0], 0.1, 1e-3, friction=friction)
    np.testing.assert_allclose(ours.friction_rows, [[0.6, 0.6], [0.8, 0.8], [0.05, 0.05]],
                               rtol=1e-15)
    np.testing.assert_array_equal(theirs.friction_rows, ours.friction_rows)
    # MuJoCo damps in its own joints; its hook applies the rest, with the one smoothing
    np.testing.assert_array_equal(theirs.loop_friction_rows, [[0.2, 0.2], [0.8, 0.8],
                                                              [0.05, 0.05]])
    a = nf.simulate(model, None, None, [0.1, 0.0], [1.0, -1.0], 0.5, 1e-3, friction=friction)
    b = nf.simulate(plant, None, None, [0.1, 0.0], [1.0, -1.0], 0.5, 1e-3, friction=friction)
    np.testing.assert_allclose(b.q, a.q, atol=1e-10)


def test_every_engine_writes_the_same_settings():
    model = nf.load_model(nf.paper_urdf())
    options = {"disturbance": nf.SinusoidTorque(0.5, 1.0), "friction": nf.Friction(0.1),
               "noise": nf.MeasurementNoise(q_std=1e-5, seed=2), "actuator_limit": 50.0,
               "record_every": 2}
    reference = nf.SinusoidReference(amplitude=0.2, frequency=0.5)
    q0 = np.array([0.1, -0.1])
    serial = nf.simulate(model, nf.SMC(model), reference, q0, np.zeros(2), 0.2, 1e-3, **options)
    batch = simulate_batch(model, nf.SMC(model), reference, [q0], [np.zeros(2)], 0.2, 1e-3,
                           disturbances=[options["disturbance"]],
                           frictions=[options["friction"]], noises=[options["noise"]],
                           actuator_limit=50.0, record_every=2, threads=1)[0]
    assert batch.settings == serial.settings
    for key in ("disturbance", "friction", "noise", "actuator_limit", "joint_dynamics",
                "record_every", "plant_engine"):
        assert key in serial.settings
    for name in ("q", "v", "tau", "s", "e", "t", "q_ref"):
        np.testing.assert_array_equal(getattr(batch, name), getattr(serial, name), name)
    mujoco = nf.simulate(nf.MujocoPlant(nf.paper_urdf()), nf.SMC(model), reference, q0,
                         np.zeros(2), 0.2, 1e-3, **options)
    extra = set(mujoco.settings) - set(serial.settings)
    assert extra == {"mujoco", "contacts", "joint_limits"}
    assert set(serial.settings) <= set(mujoco.settings)
    assert mujoco.settings["plant_engine"] == "mujoco" and serial.settings["plant_engine"] == \
        "pinocchio"


def test_the_batched_loop_checks_references_and_memory(monkeypatch):
    model = nf.load_model(nf.paper_urdf())

    class Broken:  # a reference of one's own, not a Reference: its samples checked still
        def sample(self, model, t):
            values = np.zeros((len(t), model.nv))
            values[len(t) // 2] = np.nan
            return values, values, values

    with pytest.raises(nf.NonFiniteInputError, match="q_ref is not finite"):
        simulate_batch(model, nf.SMC(model), Broken(), [np.zeros(2)] * 2, [np.zeros(2)] * 2,
                       0.1, 1e-3, threads=1)
    monkeypatch.setattr(run_core, "check_log_memory",
                        lambda *a, runs=1, **k: (_ for _ in ()).throw(
                            InsufficientMemoryError(f"{runs} runs", needed=1, available=0)))
    with pytest.raises(InsufficientMemoryError, match="3 runs"):
        simulate_batch(model, nf.SMC(model), None, [np.zeros(2)] * 3, [np.zeros(2)] * 3,
                       0.1, 1e-3, threads=1)


def test_a_diverged_batched_run_keeps_its_partial_result():
    model = nf.load_model(nf.paper_urdf())
    q0 = [np.zeros(2), np.array([0.1, 0.0])]
    results = simulate_batch(model, nf.SMC(model), None, q0, [np.zeros(2), np.zeros(2)], 0.2,
                             1e-3, disturbances=[nf.StepTorque(1e12, 0.05), None],
                             velocity_bound=100.0, threads=1)
    error, ok = results
    assert isinstance(error, nf.SimulationDivergedError) and isinstance(ok, nf.Result)
    assert error.result is not None and 0 < len(error.result.t) < 200
    assert error.result.settings["disturbance"].startswith("StepTorque")


def test_a_plant_that_is_neither_is_refused():
    model = nf.load_model(nf.paper_urdf())
    with pytest.raises(InvalidInputError, match=r"plant must be a pinocchio\.Model or an engine "
                                                "plant"):
        nf.simulate(object(), None, None, [0, 0], [0, 0], 0.1, 1e-3)
    with pytest.raises(InvalidInputError, match="joint_dynamics must be True or False"):
        nf.simulate(model, None, None, [0, 0], [0, 0], 0.1, 1e-3, joint_dynamics=1)
