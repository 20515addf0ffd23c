"""A law of one's own in studies: on the serial, process and Dask engines, from the command
line, in tuning and on resume; its rows labelled by its name, its gains from the study."""

from __future__ import annotations

import json
import textwrap
import warnings

import numpy as np
import pytest

import nftsmc_pin as nf
from nftsmc_pin.cli import main
from nftsmc_pin.exceptions import EngineNotice, InvalidInputError
from nftsmc_pin.study import Study, monte_carlo, tune
from nftsmc_pin.study.scenario import Scenario

URDF = str(nf.paper_urdf())

#: A PD law on Pinocchio's RNEA: computed torque written with NumPy, in a module of its own.
MODULE = '''
import numpy as np
import pinocchio as pin


class PDLaw:
    """a_cmd = a_ref - kp e - kd ė, tau = RNEA(q, v, a_cmd)."""

    def __init__(self, model, kp=100.0, kd=20.0):
        self.model, self.data = model, model.createData()
        self.gains = {"kp": np.broadcast_to(kp, model.nv).astype(float),
                      "kd": np.broadcast_to(kd, model.nv).astype(float)}

    def compute(self, q, v, q_ref, v_ref, a_ref):
        e = q - q_ref
        a = a_ref - self.gains["kp"] * e - self.gains["kd"] * (v - v_ref)
        return pin.rnea(self.model, self.data, q, v, a).copy()


class Named(PDLaw):
    name = "pd"


class NoCompute:
    def __init__(self, model):
        pass


class Picky(PDLaw):
    def __init__(self, model, kp=100.0, kd=20.0):
        if kp < 0:
            raise ValueError(f"kp must be >= 0, not {kp}")
        super().__init__(model, kp, kd)


class Broken(PDLaw):
    def compute(self, q, v, q_ref, v_ref, a_ref):
        return 1 / 0
'''


@pytest.fixture
def laws(tmp_path, monkeypatch):
    """The module ``mylaws`` in a temporary folder on sys.path (as a user's current folder)."""
    (tmp_path / "mylaws.py").write_text(textwrap.dedent(MODULE))
    monkeypatch.syspath_prepend(str(tmp_path))
    import mylaws

    return mylaws


def study(**scenario) -> Study:
    base = {"urdf": URDF, "duration": 0.3, "friction": {"viscous": 0.1},
            "noise": {"q_std": 1e-5}}
    return Study(Scenario(**{**base, **scenario}),
                 {"initial_error": (-0.1, 0.1), "plant.mass_scale": (0.9, 1.1),
                  "disturbance.sine": (0.0, 1.0)})


#: The library's computed torque as PDLaw computes it: the plain law, the torque of the
#: period's start (the library's compensates the zero-order hold by default).
PLAIN = {"controller": "computed_torque", "gains": {"hold_period": None}}


def metric_rows(table, label):
    return [{k: v for k, v in row.items() if k not in ("controller",)}
            for row in table.select(label)]


@pytest.fixture(scope="module")
def reference_table():
    return monte_carlo(study(**PLAIN), ["computed_torque"], n=4, seed=5)


@pytest.mark.parametrize("engine", ["serial", "processes", "dask"])
def test_a_users_law_gives_computed_torques_table_on_every_engine(laws, reference_table,
                                                                  engine):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", EngineNotice)
        table = monte_carlo(study(), [laws.PDLaw, "smc"], n=4, seed=5, engine=engine,
                            workers=2)
    assert table.controllers == ("PDLaw", "smc")
    assert [row["status"] for row in table.rows] == ["ok"] * 8
    assert metric_rows(table, "PDLaw") == metric_rows(reference_table, "computed_torque")


def test_the_law_by_its_import_path_and_by_its_name(laws, reference_table):
    by_path = monte_carlo(study(), ["mylaws:Named"], n=4, seed=5)
    assert by_path.controllers == ("pd",)  # its name attribute labels its rows
    assert metric_rows(by_path, "pd") == metric_rows(reference_table, "computed_torque")


def test_the_study_files_gains_apply_to_its_own_users_law(laws, reference_table):
    gains = {"kp": 60.0, "kd": 12.0}
    own = monte_carlo(study(controller="mylaws:PDLaw", gains=gains), [laws.PDLaw], n=4, seed=5)
    library = monte_carlo(study(controller="computed_torque", gains={**gains, **PLAIN["gains"]}),
                          ["computed_torque"], n=4, seed=5)
    assert metric_rows(own, "PDLaw") == metric_rows(library, "computed_torque")
    assert metric_rows(own, "PDLaw") != metric_rows(reference_table, "computed_torque")


def test_the_batched_engine_runs_a_users_law_serially_with_one_notice(laws, reference_table):
    with pytest.warns(EngineNotice) as notices:
        table = monte_carlo(study(), [laws.PDLaw], n=4, seed=5, engine="batched")
    messages = [str(w.message) for w in notices if w.category is EngineNotice]
    assert messages == ["engine batched: 4 of 4 runs are of laws of your own (PDLaw), which "
                        "the batched simulator does not compile; they run serially in this "
                        "process"]
    assert metric_rows(table, "PDLaw") == metric_rows(reference_table, "computed_torque")


def test_a_users_law_study_resumes(laws, tmp_path, reference_table):
    out = tmp_path / "out"
    monte_carlo(study(), [laws.PDLaw, "smc"], n=4, seed=5, out=out)
    lines = (out / "runs.jsonl").read_text().splitlines()
    header = json.loads(lines[0])["study"]
    assert header["controllers"] == ["PDLaw", "smc"]
    assert header["laws"] == {"PDLaw": "mylaws:PDLaw"}
    (out / "runs.jsonl").write_text("\n".join(lines[:4]) + "\n")  # as if interrupted
    table = monte_carlo(study(), [laws.PDLaw, "smc"], n=4, seed=5, out=out, resume=True)
    assert metric_rows(table, "PDLaw") == metric_rows(reference_table, "computed_torque")
    with pytest.raises(InvalidInputError, match="another study"):  # another law: refused
        monte_carlo(study(), [laws.Named, "smc"], n=4, seed=5, out=out, resume=True)


def test_tuning_a_users_law_on_every_engine(laws):
    def tuned(law, engine):
        return tune(law, study(), {"kp": (20.0, 200.0)}, n_scenarios=1, maxiter=2, popsize=2,
                    engine=engine, workers=2)

    result = tuned(laws.PDLaw, "serial")
    assert set(result.gains) == {"kp", "kd"} and 20.0 <= result.gains["kp"] <= 200.0
    assert result.baseline_gains == {"kp": 100.0, "kd": 20.0}
    assert result.failed_runs == 0
    parallel = tuned("mylaws:PDLaw", "processes")  # workers import it by its module
    assert parallel.gains == result.gains and parallel.cost == result.cost
    library = tune("computed_torque", study(**PLAIN), {"kp": (20.0, 200.0)}, n_scenarios=1,
                   maxiter=2, popsize=2)
    assert library.cost == result.cost and library.gains["kp"] == result.gains["kp"]


def test_bad_laws_are_refused_before_the_study(laws):
    for law, message in (("mylaws:Missing", "the module 'mylaws' has no class 'Missing'"),
                         ("nolaws:PDLaw", "cannot import the module 'nolaws'"),
                         ("mylaws:NoCompute", "has no method compute"),
                         (laws.NoCompute, "has no method compute"),
                         ("pid", "unknown controller 'pid'"),
                         (42, "a law is a name")):
        with pytest.raises(InvalidInputError, match=message):
            monte_carlo(study(), [law], n=2)
    with pytest.raises(InvalidInputError, match=r"\['smc'\] given twice"):
        monte_carlo(study(), ["smc", nf.SMC], n=2)
    with pytest.raises(InvalidInputError, match="defined inside a function"):
        class Local(laws.PDLaw):
            pass

        monte_carlo(study(), [Local], n=2)


def test_a_law_defined_in_main_is_refused_for_dask_only():
    import types

    main_law = types.new_class("MainLaw", (), {}, lambda ns: ns.update(
        compute=lambda self, *a: None, __module__="__main__"))
    main_law.__module__ = "__main__"
    with pytest.raises(InvalidInputError, match="Dask workers cannot import it"):
        monte_carlo(study(), [main_law], n=2, engine="dask")


def test_the_command_line_runs_a_users_law_from_the_current_folder(laws, tmp_path,
                                                                  monkeypatch, capsys,
                                                                  reference_table):
    monkeypatch.chdir(tmp_path)
    file = tmp_path / "study.toml"
    file.write_text(f'urdf = "{URDF}"\nduration = 0.3\n[friction]\nviscous = 0.1\n'
                    '[noise]\nq_std = 1e-5\n[sample]\ninitial_error = [-0.1, 0.1]\n'
                    '[sample.plant]\nmass_scale = [0.9, 1.1]\n'
                    '[sample.disturbance]\nsine = [0.0, 1.0]\n')
    code = main(["montecarlo", "--scenario", str(file), "--controllers", "mylaws:PDLaw", "smc",
                 "--runs", "4", "--seed", "5", "--out", "out", "--no-figures", "--quiet",
                 "--engine", "processes", "--workers", "2"])
    output = capsys.readouterr()
    assert code == 0, output.err
    rows = [json.loads(line) for line in (tmp_path / "out" / "runs.jsonl").read_text()
            .splitlines()[1:]]
    ours = sorted((r for r in rows if r["controller"] == "PDLaw"), key=lambda r: r["sample"])
    assert [{k: v for k, v in r.items() if k != "controller"} for r in ours] == \
        metric_rows(reference_table, "computed_torque")
    code = main(["simulate", "--urdf", URDF, "--controller", "mylaws:PDLaw", "--gain", "kp=50",
                 "--duration", "0.2", "--out", "sim", "--no-figures", "--json"])
    output = capsys.readouterr()
    assert code == 0, output.err
    assert json.loads(output.out)["settings"]["controller"] == "PDLaw"
    for bad, message in (("mylaws:Missing", "has no class 'Missing'"),
                         ("nolaws:PDLaw", "cannot import the module 'nolaws'"),
                         ("mylaws:NoCompute", "has no method compute")):
        assert main(["simulate", "--urdf", URDF, "--controller", bad, "--out", "x"]) == 2
        err = capsys.readouterr().err
        assert message in err and len(err.strip().splitlines()) == 1


def test_every_engine_gives_the_same_users_law_table_with_a_chunked_batch(laws):
    """Library laws batched, the user's law serial, in one study: the serial table."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", EngineNotice)
        auto = monte_carlo(study(), [laws.PDLaw, "nftsmc"], n=6, seed=1, engine="auto",
                           workers=2)
    serial = monte_carlo(study(), [laws.PDLaw, "nftsmc"], n=6, seed=1)
    for label in ("PDLaw", "nftsmc"):
        for a, b in zip(auto.select(label), serial.select(label), strict=True):
            assert a.keys() == b.keys()
            for key in a:
                if isinstance(a[key], float):
                    np.testing.assert_allclose(a[key], b[key], rtol=1e-9, atol=1e-12)
                else:
                    assert a[key] == b[key]


def test_a_users_laws_own_errors_are_the_librarys_in_one_line(laws, tmp_path, capsys):
    """Its constructor's error is bad input (exit 2), its compute's a failed run (exit 1)."""
    model = nf.load_model(nf.paper_urdf())
    with pytest.raises(InvalidInputError, match=r"Picky\(model, \*\*gains\) raised "
                                                r"ValueError: kp must be >= 0, not -1"):
        Scenario(urdf=URDF, controller="mylaws:Picky", gains={"kp": -1.0}) \
            .make_controller(model)
    with pytest.raises(nf.RunFailedError, match=r"Broken.compute\(q, v, q_ref, v_ref, "
                                                r"a_ref\) raised ZeroDivisionError") as caught:
        nf.simulate(model, laws.Broken(model), None, [0.1, 0.0], [0.0, 0.0], 0.1, 1e-3)
    assert isinstance(caught.value.__cause__, ZeroDivisionError)
    table = monte_carlo(study(), [laws.Broken, "mylaws:Picky"], n=2, seed=1)
    assert {row["status"] for row in table.rows} == {"error", "ok"}
    assert "ZeroDivisionError" in table.select("Broken")[0]["error"]
    for args, code, message in (
            (["--controller", "mylaws:Picky", "--gain", "kp=-1"], 2, "kp must be >= 0"),
            (["--controller", "mylaws:Broken"], 1, "raised ZeroDivisionError")):
        assert main(["simulate", "--urdf", URDF, "--duration", "0.1", "--no-figures", "--quiet",
                     "--out", str(tmp_path / "out"), *args]) == code
        err = capsys.readouterr().err
        assert message in err and len(err.strip().splitlines()) == 1, err
