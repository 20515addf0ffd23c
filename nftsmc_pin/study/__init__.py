"""Studies at scale: Monte Carlo robustness and gain tuning.

Runs go to serial, process, Dask or batched engines (:mod:`.engines`).
"""

from .engines import ENGINES, make_engine
from .montecarlo import Study, StudyTable, monte_carlo
from .tune import Cost, TuneResult, tune

__all__ = ["ENGINES", "Cost", "Study", "StudyTable", "TuneResult", "make_engine", "monte_carlo",
           "tune"]
