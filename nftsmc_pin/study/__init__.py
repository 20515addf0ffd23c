"""Studies at scale: Monte Carlo robustness and gain tuning.

* :mod:`.scenario`: one experiment as data; :mod:`.samples`: a study's ranges and draws;
* :mod:`.montecarlo`: every controller on the sampled conditions; :mod:`.table`: its rows;
* :mod:`.tuning`: the gains that minimise a cost over sampled scenarios;
* :mod:`.engines`: where runs execute (serial, processes, Dask, batched); :mod:`.chunks`:
  what one engine task runs; :mod:`.runs`: one run to one row; :mod:`.store`: the
  results file.

The names below are imported on first use: ``tune`` loads SciPy's optimiser, which the
rest of a study does not need.
"""

from __future__ import annotations

import importlib as _importlib

#: Names of this package, their module.
_NAMES = {
    "ENGINES": "engines", "make_engine": "engines", "monte_carlo": "montecarlo",
    "Study": "samples", "Scenario": "scenario", "StudyTable": "table",
    "Cost": "tuning", "TuneResult": "tuning", "tune": "tuning",
}

__all__ = sorted(_NAMES)


def __getattr__(name: str):
    """The names of :data:`_NAMES`, imported when first asked for."""
    module = _NAMES.get(name)
    if module is None:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    value = getattr(_importlib.import_module(f"{__name__}.{module}"), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(_NAMES))
