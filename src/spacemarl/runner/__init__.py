"""Execute experiment grids in-process, on a spawned process pool, or as Ray tasks.

``run_grid(cells, out_dir, backend=...)`` returns ``{cell.key: result}``; see
:mod:`spacemarl.runner.grid` for the cell contract and ``docs/runner.md`` for the backends.
"""

from spacemarl.runner.grid import Cell, CellError, cell_dir, load_result, result_path
from spacemarl.runner.run import BACKENDS, run_grid

__all__ = ["BACKENDS", "Cell", "CellError", "cell_dir", "load_result", "result_path", "run_grid"]
