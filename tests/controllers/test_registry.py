"""The one list of laws: names, classes and import paths, defaults, and the recipe each
compiled law follows (docs/architecture.md, "add a compiled law")."""

from __future__ import annotations

import inspect
import re
import sys
import types

import numpy as np
import pinocchio as pin
import pytest

import nftsmc_pin as nf
from nftsmc_pin.cli import build_parser
from nftsmc_pin.controllers import kernels, layout, registry
from nftsmc_pin.controllers.base import Controller
from nftsmc_pin.exceptions import InvalidInputError
from nftsmc_pin.reproduction import PAPER_CONTROLLERS
from nftsmc_pin.robust import laws as design_laws


class PDLaw:
    name = "PD"

    def __init__(self, model, kp=100.0, kd=20.0):
        self.gains = {"kp": kp, "kd": kd}

    def compute(self, q, v, q_ref, v_ref, a_ref):
        return np.zeros(len(v))


class Anything:
    def __init__(self, model, **gains):
        self.gains = gains

    def compute(self, q, v, q_ref, v_ref, a_ref):
        return np.zeros(len(v))


def test_the_registry_is_the_one_list():
    assert registry.law_names()[:4] == ("nftsmc", "smc", "tsmc", "computed_torque")
    assert [registry.law_class(name) for name in registry.LIBRARY_LAWS] == [
        nf.NFTSMC, nf.SMC, nf.TSMC, nf.ComputedTorque]
    # the paper's rerun and the design take their laws from it
    assert set(PAPER_CONTROLLERS.values()) <= set(registry.law_names())
    assert [registry.law_class(k).name for k in PAPER_CONTROLLERS.values()] == list(
        PAPER_CONTROLLERS)
    assert set(design_laws.LAWS) <= set(registry.law_names())


def test_the_command_line_takes_the_registrys_names():
    parser = build_parser()
    sub = next(a for a in parser._actions if a.dest == "command")
    for command in ("simulate", "montecarlo", "tune"):
        help_text = sub.choices[command].format_help()
        for name in registry.LIBRARY_LAWS:
            assert name in help_text, (command, name)
        assert "module:Class" in help_text
    assert sub.choices["design"].format_help().count("nftsmc") >= 1


def test_a_law_by_name_class_or_import_path():
    module = types.ModuleType("registry_test_laws")
    module.PDLaw = PDLaw
    PDLaw.__module__ = "registry_test_laws"
    sys.modules["registry_test_laws"] = module
    try:
        assert registry.law_class("registry_test_laws:PDLaw") is PDLaw
        assert registry.law_spec(PDLaw) == "registry_test_laws:PDLaw"
    finally:
        del sys.modules["registry_test_laws"]
    assert registry.law_class("smc") is nf.SMC and registry.law_class(nf.SMC) is nf.SMC
    assert registry.law_spec(nf.SMC) == "smc" and registry.law_label(nf.SMC) == "smc"
    assert registry.law_label(PDLaw) == "PD" and registry.law_label(Anything) == "Anything"
    assert registry.is_library_law("tsmc") and not registry.is_library_law(PDLaw)


def test_a_law_named_in_any_case_or_by_its_class_name():
    for key, cls in registry.LAWS.items():
        for spelling in (key, key.upper(), cls.name, cls.name.lower(), cls.name.swapcase()):
            assert registry.registered_name(spelling) == key
            assert registry.display_name(spelling) == cls.name
    assert registry.display_name("computed_torque") == "ComputedTorque"
    assert registry.registered_name("my run") is None
    assert registry.display_name("my run") == "my run"  # a label of your own, as it is
    assert registry.display_name("mypkg.laws:MyLaw") == "mypkg.laws:MyLaw"


def test_defaults_and_gains_come_from_the_constructor():
    assert registry.default_gains(PDLaw) == {"kp": 100.0, "kd": 20.0}
    assert registry.default_gains(nf.SMC) == {"lam": 1.0, "K": 10.0, "phi": 0.006}
    registry.check_gain_names(PDLaw, {"kp": 1.0})
    registry.check_gain_names(Anything, {"whatever": 1.0})  # **gains takes any name
    with pytest.raises(InvalidInputError, match=r"unknown gain\(s\) \['ki'\] for PDLaw; its "
                                                r"gains: kp, kd"):
        registry.check_gain_names(PDLaw, {"ki": 1.0})
    model = nf.load_model(nf.paper_urdf())
    assert registry.make_controller(PDLaw, model, {"kp": 5.0}).gains == {"kp": 5.0, "kd": 20.0}


def test_register_law_names_a_law_once():
    class Mine(PDLaw):
        pass

    try:
        assert nf.register_law(Mine, "mine_for_test") is Mine
        assert registry.law_class("mine_for_test") is Mine
        assert "mine_for_test" in nf.law_names()
        assert registry.law_label(Mine) == "mine_for_test"
        nf.register_law(Mine, "mine_for_test")  # the same again: fine
        with pytest.raises(InvalidInputError, match="taken by"):
            nf.register_law(PDLaw, "mine_for_test")
        with pytest.raises(InvalidInputError, match="taken by"):
            nf.register_law(PDLaw, "smc")
        with pytest.raises(InvalidInputError, match="without ':'"):
            nf.register_law(PDLaw, "a:b")
        with pytest.raises(InvalidInputError, match="no method compute"):
            nf.register_law(type("NoCompute", (), {}))
    finally:
        registry.LAWS.pop("mine_for_test", None)


@pytest.mark.parametrize("name", registry.LIBRARY_LAWS)
def test_every_library_law_follows_the_recipe(name, robot_model, rng):
    cls = registry.law_class(name)
    module = sys.modules[cls.__module__]
    # 1. one file: its kernel id, its surface, its compiled joint law, its class
    assert cls.KERNEL == module.KERNEL and kernels.LAWS[cls.KERNEL] is module
    assert callable(module.surface) and callable(module.joint)
    assert issubclass(cls, Controller) and cls.key == name and cls.name and cls.sliding_unit
    short = module.__name__.rsplit(".", 1)[1]
    dispatch = inspect.getsource(kernels._joint_law)
    assert len(re.findall(rf"\b{short}\.joint\(", dispatch)) == 1  # one branch dispatches it
    # 2. the compiled kernel's s is the law's surface, state by state
    controller = cls(robot_model)
    for _ in range(5):
        q = _random_configuration(robot_model, rng)
        q_ref = _random_configuration(robot_model, rng)
        v, v_ref, a_ref = (rng.uniform(-1, 1, robot_model.nv) for _ in range(3))
        controller.compute(q, v, q_ref, v_ref, a_ref)
        e, ed = controller.error, controller.error_rate
        f, g = cls.sliding_surface(controller.gains, e, ed)
        np.testing.assert_allclose(controller.sliding_variable, f + g, rtol=1e-13, atol=1e-15)
    assert np.shares_memory(controller.sliding_view(), controller._out[layout.S])


def _random_configuration(model, rng):
    q = pin.randomConfiguration(model, -np.ones(model.nq), np.ones(model.nq))
    return pin.normalize(model, q)
