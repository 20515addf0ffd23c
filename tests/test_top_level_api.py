"""The library's face: ``nf.simulate(...)`` and ``nf.metrics(...)`` at the top level, while
``nftsmc_pin.simulate`` and ``nftsmc_pin.metrics`` stay the modules users import from."""

from __future__ import annotations

import inspect
import pickle
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import nftsmc_pin as nf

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


def test_top_level_simulate_and_metrics_are_the_functions():
    from nftsmc_pin.metrics import metrics
    from nftsmc_pin.simulate import simulate

    result = paper_run(nf.simulate)
    reference = paper_run(simulate)
    assert isinstance(result, nf.Result)
    np.testing.assert_array_equal(result.q, reference.q)  # the same run, bit for bit
    np.testing.assert_array_equal(nf.metrics(result).iae, metrics(reference).iae)
    assert isinstance(nf.metrics(result), nf.Metrics)


def test_the_submodules_stay_modules():
    import nftsmc_pin.metrics
    import nftsmc_pin.simulate
    import nftsmc_pin.simulate as module
    from nftsmc_pin import simulate as same
    from nftsmc_pin.simulate import Result, simulate

    assert inspect.ismodule(nftsmc_pin.simulate) and inspect.ismodule(nftsmc_pin.metrics)
    assert module is same is sys.modules["nftsmc_pin.simulate"]
    assert Result is nf.Result and inspect.isfunction(simulate)
    assert module.simulate is simulate
    assert callable(nf.simulate) and callable(nf.metrics)
    assert "duration" in inspect.signature(nf.simulate).parameters
    assert "tolerance" in inspect.signature(nf.metrics).parameters


def test_top_level_names():
    for name in ("simulate", "Result", "metrics", "Metrics", "SinusoidReference",
                 "QuinticReference", "Reference", "ConstantTorque", "StepTorque",
                 "SinusoidTorque", "RandomTorque", "SumTorque", "ExternalTorque", "Friction",
                 "MeasurementNoise"):
        assert name in nf.__all__ and getattr(nf, name) is not None
    from nftsmc_pin import disturbance, reference

    assert nf.Friction is disturbance.Friction and nf.QuinticReference is reference.QuinticReference
    assert nf.__all__ == sorted(nf.__all__, key=lambda n: (not n.isupper(), n[0].islower(), n))


def test_results_and_functions_pickle():
    result = paper_run(nf.simulate, duration=0.05)
    copy = pickle.loads(pickle.dumps(result))
    np.testing.assert_array_equal(copy.q, result.q)
    from nftsmc_pin.simulate import simulate

    assert pickle.loads(pickle.dumps(simulate)) is simulate
    assert pickle.loads(pickle.dumps(nf.Friction(0.1, 0.2))) == nf.Friction(0.1, 0.2)


def test_the_process_engine_still_works(tmp_path):
    """Worker processes unpickle tasks through the submodules: a processes study runs."""
    from nftsmc_pin.study import monte_carlo

    study = tmp_path / "study.toml"
    study.write_text(f'urdf = "{nf.paper_urdf()}"\nduration = 0.05\n'
                     "[sample.plant]\nmass_scale = [0.9, 1.1]\n")
    table = monte_carlo(study, ["smc"], n=2, engine="processes", workers=2)
    assert [row["status"] for row in table.rows] == ["ok", "ok"]


def test_a_fresh_interpreter_sees_the_same_face():
    code = ("import nftsmc_pin as nf, nftsmc_pin.simulate as m, inspect; "
            "from nftsmc_pin.metrics import metrics; "
            "assert inspect.ismodule(m) and m.simulate.__module__ == 'nftsmc_pin.simulate'; "
            "print(callable(nf.simulate), nf.metrics.metrics is metrics)")
    result = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                            cwd=CHECKOUT, check=False)
    assert result.returncode == 0, result.stderr
    assert result.stdout.split() == ["True", "True"]


def test_calling_the_modules_passes_errors_through():
    model = nf.load_model(nf.paper_urdf())
    with pytest.raises(nf.InvalidInputError, match="dt"):
        nf.simulate(model, nf.SMC(model), None, np.zeros(2), np.zeros(2), 1.0, -1e-3)
    with pytest.raises(nf.InvalidInputError, match="Result"):
        nf.metrics(None)
