"""Studies at scale: Monte Carlo robustness and gain tuning.

* :mod:`.scenario`: one experiment as data; :mod:`.samples`: a study's ranges and draws;
* :mod:`.montecarlo`: every controller on the sampled conditions; :mod:`.table`: its rows;
* :mod:`.tune`: the gains that minimise a cost over sampled scenarios;
* :mod:`.engines`: where runs execute (serial, processes, Dask, batched); :mod:`.chunks`:
  what one engine task runs; :mod:`.runs`: one run to one row; :mod:`.store`: the
  results file.
"""

from .engines import ENGINES, make_engine
from .montecarlo import monte_carlo
from .samples import Study
from .scenario import Scenario
from .table import StudyTable
from .tune import Cost, TuneResult, tune

__all__ = ["ENGINES", "Cost", "Scenario", "Study", "StudyTable", "TuneResult", "make_engine",
           "monte_carlo", "tune"]
