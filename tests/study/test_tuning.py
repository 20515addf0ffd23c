"""Tuning inside each law's sampled-data limit: the constraint, the refusal, the bounds, the
warnings.

The study is the README's (``examples/data/paper_montecarlo.toml``: the paper's arm, payload,
mass and disturbance sampled, dt = 1 ms), its runs cut to 0.3 s so the file runs in seconds.
The limit is checked against dt K/φ computed here from the gains, not by the tuner's code.
"""

from __future__ import annotations

import dataclasses
import math
import warnings
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest

from nftsmc_pin.exceptions import DiscretizationWarning, InvalidInputError
from nftsmc_pin.study import Study, tune
from nftsmc_pin.study.scenario import Scenario
from nftsmc_pin.study.tuning import BOUND_TOLERANCE, SAMPLING_RATIO, Objective

README_STUDY = Path(__file__).resolve().parents[2] / "examples" / "data" / "paper_montecarlo.toml"
DT = 1e-3  # the study's period [s]
SMALL = {"n_scenarios": 1, "maxiter": 3, "popsize": 4}


def readme_study(**scenario) -> Study:
    """The README's study, 0.3 s long (and ``scenario``'s other values)."""
    study = Study.from_toml(README_STUDY)
    study.scenario = dataclasses.replace(study.scenario, **{"duration": 0.3, **scenario})
    assert study.scenario.dt == DT
    return study


def ratio(gains: dict) -> float:
    """dt K/φ, largest over the joints: the reference the tuner must keep."""
    return DT * float(np.max(np.asarray(gains["K"]) / np.asarray(gains["phi"])))


@pytest.fixture
def evaluated(monkeypatch):
    """Every gain vector the tuner runs (serial engine), as its gains."""
    seen = []
    outcome = Objective.outcome

    def recording(self, x):
        seen.append(self.gains(x))
        return outcome(self, x)

    monkeypatch.setattr(Objective, "outcome", recording)
    return seen


# -- every candidate inside the limit ----------------------------------------------------

@pytest.mark.parametrize("bounds", [{"K": (1.0, 60.0)},
                                    {"K": (1.0, 60.0), "phi": (0.001, 0.05)}],
                         ids=["K", "K-and-phi"])
def test_no_candidate_goes_beyond_the_sampled_data_limit(evaluated, bounds):
    """The README's ``--bound K=1,60``: the old tuner ran K up to 60 (dt K/φ = 10) and
    returned K = 22.6 (3.8); now neither a candidate nor the answer exceeds 1."""
    result = tune("smc", readme_study(), bounds, **SMALL)
    assert len(evaluated) == result.evaluations + 1  # the candidates and the start
    candidates = evaluated[1:]  # the first is the start (K = 10: 1.67), the baseline
    assert ratio(evaluated[0]) == pytest.approx(10 / 6)
    assert max(ratio(g) for g in candidates) <= SAMPLING_RATIO
    assert result.sampling_limit == SAMPLING_RATIO == 1.0
    assert ratio(result.gains) <= 1.0
    assert result.sampling_ratio == pytest.approx(ratio(result.gains), rel=1e-12)
    assert result.baseline_sampling_ratio == pytest.approx(10 / 6)
    # a search that uses the room it has: the best K is near the limit, not at K = 1
    assert ratio(result.gains) > 0.5


def test_the_search_box_is_cut_to_the_limit():
    result = tune("smc", readme_study(), {"K": (1.0, 60.0), "lam": (0.5, 5.0)}, **SMALL)
    low, high = result.searched_bounds["K"]
    assert low == 1.0 and high == pytest.approx(6.0, rel=1e-12) and high <= 6.0
    assert result.searched_bounds["lam"] == (0.5, 5.0)  # lam does not change dt K/φ
    two = tune("smc", readme_study(), {"K": (1.0, 60.0), "phi": (0.001, 0.02)}, **SMALL)
    assert two.searched_bounds["K"][1] == pytest.approx(20.0, rel=1e-12)  # phi = 0.02
    assert two.searched_bounds["phi"] == (0.001, 0.02)


def test_a_larger_sampling_ratio_is_used_and_stated(evaluated):
    result = tune("smc", readme_study(), {"K": (1.0, 60.0)}, sampling_ratio=1.5, **SMALL)
    assert result.sampling_limit == 1.5
    assert max(ratio(g) for g in evaluated[1:]) <= 1.5
    assert result.searched_bounds["K"][1] == pytest.approx(9.0, rel=1e-12)


@pytest.mark.parametrize("value", [0.0, -1.0, 2.0, 3.0, math.nan, math.inf, "1", True])
def test_a_sampling_ratio_outside_0_2_is_refused(value):
    with pytest.raises(InvalidInputError, match="sampling_ratio must be"):
        tune("smc", readme_study(), {"K": (1.0, 5.0)}, sampling_ratio=value, **SMALL)


def test_no_discretization_warning_in_a_constrained_tune():
    """The old tuner warned once per run beyond dt K/φ = 2 (31 distinct gains on the README's
    example, 72-77 warnings printed by examples/paper_tuning.py)."""
    study = readme_study(controller="smc", gains={"K": 2.0})  # an admissible start
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        result = tune("smc", study, {"K": (1.0, 60.0), "phi": (0.001, 0.05)}, **SMALL)
    assert [w for w in caught if issubclass(w.category, DiscretizationWarning)] == []
    assert result.warnings == {}


def test_laws_without_a_sampled_data_ratio_are_not_constrained(evaluated):
    """NFTSMC and computed torque have no ``sampling_ratio``: their bounds are searched whole."""
    result = tune("computed_torque", readme_study(), {"kp": (10.0, 400.0)}, **SMALL)
    assert result.sampling_limit is None and result.sampling_ratio is None
    assert result.searched_bounds == {"kp": (10.0, 400.0)}
    nftsmc = tune("nftsmc", readme_study(), {"K": (0.0, 50.0)}, n_scenarios=1, maxiter=1,
                  popsize=2)
    assert nftsmc.sampling_limit is None and nftsmc.searched_bounds == {"K": (0.0, 50.0)}


class LayeredPD:
    """A PD law of one's own with a sampled-data ratio dt kd: the tuner keeps it too."""

    def __init__(self, model, kp=100.0, kd=20.0):
        self.model, self.data, self.kp, self.kd = model, model.createData(), kp, kd
        self.name = "LayeredPD"

    def sampling_ratio(self, dt):
        return dt * self.kd

    def compute(self, q, v, q_ref, v_ref, a_ref):
        a = a_ref - self.kp * (q - q_ref) - self.kd * (v - v_ref)
        return pin.rnea(self.model, self.data, q, v, a).copy()


def test_a_law_of_ones_own_with_a_sampling_ratio_is_kept_inside_it(evaluated):
    result = tune(LayeredPD, readme_study(), {"kd": (10.0, 2000.0)}, **SMALL)
    assert max(DT * g["kd"] for g in evaluated) <= 1.0
    assert result.searched_bounds["kd"][1] == pytest.approx(1000.0, rel=1e-12)
    assert result.sampling_ratio == pytest.approx(DT * result.gains["kd"])


# -- bounds without an admissible point ----------------------------------------------------

@pytest.fixture
def no_run(monkeypatch):
    """Make any simulation fail loudly: a refusal must come before the first run."""
    def refuse(*_args, **_kwargs):
        raise AssertionError("a run started before the bounds were refused")

    monkeypatch.setattr(Scenario, "run", refuse)


@pytest.mark.parametrize(("study", "bounds", "message"), [
    ({}, {"K": (20.0, 60.0)},
     "the least is 3.333, at K = 20, phi = 0.006; lower K's lower bound 20 to 6 or less"),
    ({}, {"K": (20.0, 60.0), "phi": (0.001, 0.004)},
     "lower K's lower bound 20 to 4 or less or raise phi's upper bound 0.004 to 0.02 or more"),
    ({}, {"lam": (0.5, 5.0)},  # SMC's default K = 10, phi = 0.006: 1.67 > 1
     "none of lam changes it: bound the gains that set it too (K, phi)"),
    ({"controller": "smc", "gains": {"phi": [0.006, 0.002]}}, {"K": (5.0, 10.0)},
     "at K = 5, phi = [0.006, 0.002]; lower K's lower bound 5 to 2 or less"),
], ids=["K", "K-and-phi", "fixed-K-and-phi", "phi-per-joint"])
def test_bounds_without_an_admissible_point_are_refused_at_once(no_run, study, bounds,
                                                                message):
    with pytest.raises(InvalidInputError) as caught:
        tune("smc", readme_study(**study), bounds, **SMALL)
    text = str(caught.value)
    assert "no gains inside the bounds keep smc's sampled-data ratio dt K/phi <= 1" in text
    assert message in text and "or allow a larger sampling ratio (below 2)" in text
    assert "\n" not in text


def test_tsmcs_default_layer_is_refused_unless_k_or_phi_is_tuned(no_run):
    """TSMC's paper gains have dt K/φ = 45 at 1 kHz: tuning alpha alone is refused."""
    with pytest.raises(InvalidInputError, match="the least is 45, at alpha = 1, K = 180"):
        tune("tsmc", readme_study(), {"alpha": (1.0, 3.0)}, **SMALL)


# -- optima on a bound -----------------------------------------------------------------------

def test_an_optimum_on_a_bound_is_reported():
    """K's range 1..3, where IAE falls with K: the start K = 3, on its upper bound, wins."""
    bounds = {"K": (1.0, 3.0)}
    result = tune("smc", readme_study(controller="smc", gains={"K": 3.0}), bounds, **SMALL)
    assert result.gains["K"] == pytest.approx(3.0, abs=1e-9)
    assert result.on_bounds == {"K": "upper"}
    assert result.cost < result.baseline_cost or result.gains == result.baseline_gains


def test_an_optimum_inside_its_range_is_not_reported():
    """K's range 1..5 with the start at 1.5: nothing of it is within 2 % of a bound."""
    bounds = {"K": (1.0, 5.0)}
    result = tune("smc", readme_study(controller="smc", gains={"K": 1.5}), bounds, maxiter=0,
                  n_scenarios=1, popsize=4)
    for name, side in result.on_bounds.items():  # each report is true
        low, high = bounds[name]
        edge = low if side == "lower" else high
        assert abs(result.gains[name] - edge) <= BOUND_TOLERANCE * (high - low)
    if abs(result.gains["K"] - 1.0) > 0.08 and abs(result.gains["K"] - 5.0) > 0.08:
        assert result.on_bounds == {}


# -- warnings: one per kind --------------------------------------------------------------------

class Warns(LayeredPD):
    """A law of one's own that warns at every control step."""

    def compute(self, q, v, q_ref, v_ref, a_ref):
        warnings.warn(f"step at q = {q[0]:.6f}", RuntimeWarning, stacklevel=2)
        return super().compute(q, v, q_ref, v_ref, a_ref)


@pytest.mark.parametrize("engine", ["serial", "processes"])
def test_each_kind_of_warning_is_issued_once_with_its_count(engine):
    study = readme_study(duration=0.05)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        result = tune(Warns, study, {"kp": (50.0, 150.0)}, n_scenarios=2, maxiter=2,
                      popsize=2, engine=engine, workers=2)
    runtime = [w for w in caught if issubclass(w.category, RuntimeWarning)]
    assert len(runtime) == 1
    steps = round(0.05 / DT)
    assert result.warnings == {"RuntimeWarning": result.runs * steps}
    assert f"[{result.runs * steps} such warning(s) in the tuning's runs]" in str(
        runtime[0].message)
    assert str(runtime[0].message).startswith("step at q = ")
