"""The library's face: every verb a function, the classes and every exception at the top, a
true ``__all__``, the optional MuJoCo plant loaded lazily, the old import paths as aliases."""

from __future__ import annotations

import inspect
import pickle
import subprocess
import sys
import warnings
from pathlib import Path

import numpy as np
import pytest

import nftsmc_pin as nf
from nftsmc_pin import _moved, exceptions

CHECKOUT = Path(nf.__file__).resolve().parents[1]


def paper_run(simulate, duration=0.2):
    model = nf.load_model(nf.paper_urdf())
    controller = nf.NFTSMC(model, k1=5.0, k2=0.8, gamma=1.5, beta=1.2, rho=0.7, delta=0.1,
                           K=0.2, j=2)
    reference = nf.SinusoidReference(amplitude=0.3, frequency=0.2)
    q0 = np.array([0.1, -0.1])
    return simulate(model, controller, reference, q0, np.zeros(2), duration, 1e-3,
                    disturbance=nf.SinusoidTorque(0.5, 1.0), friction=nf.Friction(0.1, 0.0),
                    noise=nf.MeasurementNoise(q_std=1e-5, seed=1))


def test_the_verbs_are_functions():
    for name in ("simulate", "metrics", "monte_carlo", "tune", "design", "load_model",
                 "verify", "sign_j", "sig", "paper_urdf", "example_robot_urdf",
                 "scale_inertias", "add_payload", "register_law", "law_names"):
        assert inspect.isfunction(getattr(nf, name)), name
    assert "duration" in inspect.signature(nf.simulate).parameters
    assert "tolerance" in inspect.signature(nf.metrics).parameters
    assert "budget" in inspect.signature(nf.design).parameters


def test_top_level_simulate_and_metrics_are_the_modules_functions():
    from nftsmc_pin.sim.loop import simulate
    from nftsmc_pin.sim.metrics import metrics

    assert nf.simulate is simulate and nf.metrics is metrics
    result = paper_run(nf.simulate)
    reference = paper_run(simulate)
    assert isinstance(result, nf.Result)
    np.testing.assert_array_equal(result.q, reference.q)  # the same run, bit for bit
    np.testing.assert_array_equal(nf.metrics(result).iae, metrics(reference).iae)
    assert isinstance(nf.metrics(result), nf.Metrics)


def test_the_classes_are_at_the_top():
    from nftsmc_pin.robust.budget import Uncertainty
    from nftsmc_pin.robust.guarantee import Design
    from nftsmc_pin.sim.result import Result
    from nftsmc_pin.study.table import StudyTable

    assert nf.Result is Result and nf.StudyTable is StudyTable
    assert nf.Uncertainty is Uncertainty and nf.Design is Design
    from nftsmc_pin.sim.disturbance import Friction
    from nftsmc_pin.sim.reference import QuinticReference

    assert nf.Friction is Friction and nf.QuinticReference is QuinticReference


def test_every_library_exception_and_warning_is_at_the_top():
    ours = {name for name, value in vars(exceptions).items()
            if inspect.isclass(value) and issubclass(value, Exception | Warning)
            and value.__module__ == exceptions.__name__}
    assert len(ours) == 32
    assert nf.RobotInterrupted in vars(nf).values()  # a KeyboardInterrupt, at the top too
    for name in ours:
        assert name in nf.__all__ and getattr(nf, name) is getattr(exceptions, name), name


def test_all_is_true_and_sorted():
    for name in nf.__all__:
        assert getattr(nf, name) is not None, name
    assert len(set(nf.__all__)) == len(nf.__all__)
    assert nf.__all__ == sorted(nf.__all__, key=lambda n: (not n.isupper(), n[0].islower(), n))
    public = {n for n in dir(nf) if not n.startswith("_") and not inspect.ismodule(getattr(nf, n))}
    assert public <= set(nf.__all__), sorted(public - set(nf.__all__))


def test_a_star_import_gives_all():
    namespace = {}
    exec("from nftsmc_pin import *", namespace)
    assert set(nf.__all__) - {"__version__"} <= set(namespace)


def test_mujoco_plant_is_lazy_and_names_its_extra_without_mujoco(tmp_path):
    code = ("import sys; sys.modules['mujoco'] = None\n"
            "import nftsmc_pin as nf\n"
            "assert 'nftsmc_pin.mujoco.plant' not in sys.modules\n"
            "plant_class = nf.MujocoPlant\n"
            "try:\n"
            "    plant_class(nf.paper_urdf())\n"
            "except nf.MissingExtraError as exc:\n"
            "    print(type(exc).__name__, exc)\n")
    result = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                            cwd=tmp_path, check=False)
    assert result.returncode == 0, result.stderr
    assert result.stdout.startswith("MissingExtraError")
    assert "pip install 'nftsmc-pin[mujoco]'" in result.stdout


def test_old_import_paths_are_aliases_that_say_where_the_module_went():
    for old, new in _moved.MOVED.items():
        sys.modules.pop(old, None)
        with pytest.warns(DeprecationWarning, match=f"{old} moved to {new}"):
            alias = __import__(old, fromlist=["_"])
        target = sys.modules[new]
        names = [n for n in dir(target) if not n.startswith("__")]
        assert names and all(getattr(alias, n) is getattr(target, n) for n in names)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", DeprecationWarning)
        from nftsmc_pin.scenario import Scenario
    assert Scenario is nf.Scenario


def test_the_face_functions_are_not_shadowed_by_modules():
    import nftsmc_pin.robust.designer
    import nftsmc_pin.sim.loop
    import nftsmc_pin.sim.metrics
    import nftsmc_pin.study.tuning  # noqa: F401

    assert inspect.isfunction(nf.simulate) and inspect.isfunction(nf.metrics)
    assert inspect.isfunction(nf.design) and inspect.isfunction(nf.tune)
    from nftsmc_pin.study import tune

    assert inspect.isfunction(tune)


def test_results_and_functions_pickle():
    result = paper_run(nf.simulate, duration=0.05)
    copy = pickle.loads(pickle.dumps(result))
    np.testing.assert_array_equal(copy.q, result.q)
    assert pickle.loads(pickle.dumps(nf.simulate)) is nf.simulate
    assert pickle.loads(pickle.dumps(nf.Friction(0.1, 0.2))) == nf.Friction(0.1, 0.2)


def test_the_process_engine_still_works(tmp_path):
    """Worker processes unpickle tasks through the submodules: a processes study runs."""
    study = tmp_path / "study.toml"
    study.write_text(f'urdf = "{nf.paper_urdf()}"\nduration = 0.05\n'
                     "[sample.plant]\nmass_scale = [0.9, 1.1]\n")
    table = nf.monte_carlo(study, ["smc"], n=2, engine="processes", workers=2)
    assert [row["status"] for row in table.rows] == ["ok", "ok"]


def test_a_fresh_interpreter_sees_the_same_face():
    code = ("import inspect, nftsmc_pin as nf; from nftsmc_pin.sim.metrics import metrics; "
            "assert nf.simulate.__module__ == 'nftsmc_pin.sim.loop'; "
            "print(inspect.isfunction(nf.simulate), nf.metrics is metrics, "
            "inspect.isfunction(nf.design))")
    result = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                            cwd=CHECKOUT, check=False)
    assert result.returncode == 0, result.stderr
    assert result.stdout.split() == ["True", "True", "True"]


def test_the_functions_pass_errors_through():
    model = nf.load_model(nf.paper_urdf())
    with pytest.raises(nf.InvalidInputError, match="dt"):
        nf.simulate(model, nf.SMC(model), None, np.zeros(2), np.zeros(2), 1.0, -1e-3)
    with pytest.raises(nf.InvalidInputError, match="Result"):
        nf.metrics(None)
