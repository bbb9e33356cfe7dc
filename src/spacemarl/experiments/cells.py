"""The runner cell, now :mod:`spacemarl.pipeline.cell` (re-exported here until every caller
imports it from the pipeline): ``spec_cell(key, run_spec)`` makes the cell, ``run_cell``
trains, evaluates and saves any learner's :class:`~spacemarl.pipeline.RunSpec`."""

from spacemarl.pipeline.cell import RESULT_FORMAT, RUN_CELL, run_cell, spec_cell

__all__ = ["RESULT_FORMAT", "RUN_CELL", "run_cell", "spec_cell"]
