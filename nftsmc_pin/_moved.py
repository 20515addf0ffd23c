"""The import paths of modules that moved, kept working as thin aliases (with a warning).

``import nftsmc_pin.scenario`` (the path before the package had its subpackages) gives a
module whose every attribute is the new module's (:mod:`nftsmc_pin.study.scenario`), and a
:class:`DeprecationWarning` naming the new path. Three old paths are gone, because their
names are functions of the package now: ``nftsmc_pin.simulate`` (now
:mod:`nftsmc_pin.sim.loop`), ``nftsmc_pin.metrics`` (:mod:`nftsmc_pin.sim.metrics`) and
``nftsmc_pin.design`` (:mod:`nftsmc_pin.robust`). The CHANGELOG lists what moved.
"""

from __future__ import annotations

import importlib
import importlib.abc
import importlib.machinery
import sys
import types
import warnings

#: Old module path -> new module path.
MOVED = {
    "nftsmc_pin.cli_design": "nftsmc_pin.cli.design",
    "nftsmc_pin.decimation": "nftsmc_pin.viz.decimation",
    "nftsmc_pin.disturbance": "nftsmc_pin.sim.disturbance",
    "nftsmc_pin.dynamics": "nftsmc_pin.model.dynamics",
    "nftsmc_pin.integrator": "nftsmc_pin.sim.integrator",
    "nftsmc_pin.mesh_paths": "nftsmc_pin.model.mesh_paths",
    "nftsmc_pin.mujoco_plant": "nftsmc_pin.mujoco.plant",
    "nftsmc_pin.plant": "nftsmc_pin.model.perturb",
    "nftsmc_pin.plots": "nftsmc_pin.viz.plots",
    "nftsmc_pin.reference": "nftsmc_pin.sim.reference",
    "nftsmc_pin.robots": "nftsmc_pin.model.robots",
    "nftsmc_pin.scenario": "nftsmc_pin.study.scenario",
    "nftsmc_pin.signs": "nftsmc_pin.controllers.signs",
    "nftsmc_pin.study.batched": "nftsmc_pin.sim.batched",
    "nftsmc_pin.urdf_checks": "nftsmc_pin.model.urdf_checks",
    "nftsmc_pin.viewer": "nftsmc_pin.viz.viewer",
}


class _Alias(types.ModuleType):
    """A module that reads every attribute from the module that took its place."""

    def __init__(self, name: str, target: types.ModuleType):
        super().__init__(name, f"moved to {target.__name__}")
        self.__dict__["_target"] = target

    def __getattr__(self, name: str):
        return getattr(self.__dict__["_target"], name)

    def __dir__(self) -> list[str]:
        return dir(self.__dict__["_target"])


class _Finder(importlib.abc.MetaPathFinder, importlib.abc.Loader):
    """Finds the old paths of :data:`MOVED` (and nothing else)."""

    def find_spec(self, fullname, path=None, target=None):
        if fullname not in MOVED:
            return None
        return importlib.machinery.ModuleSpec(fullname, self)

    def create_module(self, spec):
        new = MOVED[spec.name]
        warnings.warn(f"{spec.name} moved to {new}: import it from there (the old path will "
                      "go in a later version)", DeprecationWarning, stacklevel=2)
        return _Alias(spec.name, importlib.import_module(new))

    def exec_module(self, module):
        """Nothing to run: the alias reads the new module."""


def install() -> None:
    """Let the old paths be imported (once per process)."""
    if not any(isinstance(finder, _Finder) for finder in sys.meta_path):
        sys.meta_path.append(_Finder())
