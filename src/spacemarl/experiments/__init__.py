"""One module per reproduction; :data:`REPRODUCTIONS` maps each name to it.

A reproduction on the framework (:mod:`spacemarl.experiments.framework`) exposes a module-level
``REPRODUCTION`` (a :class:`~spacemarl.experiments.framework.Reproduction`), and
``REPRODUCTIONS[name]`` is that object, run by ``run_reproduction``. A reproduction not yet
moved onto the framework is its module, with a ``run()`` of its own.

The registry imports a reproduction's module only when it is looked up, so that running one
reproduction (or importing the framework) does not import every other one.
"""

from __future__ import annotations

import importlib
from collections.abc import Iterator, Mapping
from types import ModuleType
from typing import Any

MODULES: dict[str, str] = {
    "rover-rewards": "spacemarl.experiments.rover_rewards",
    "rover-alignment": "spacemarl.experiments.rover_alignment",
    "rover-coupling": "spacemarl.experiments.rover_coupling",
    "eos": "spacemarl.experiments.eos",
    "eos-lazy": "spacemarl.experiments.eos_lazy",
    "ship-tracking": "spacemarl.experiments.ship_tracking",
    "push": "spacemarl.experiments.push",
    "scouts-parameters": "spacemarl.experiments.scouts_parameters",
}


class _Registry(Mapping[str, Any]):
    """Name -> the reproduction's ``REPRODUCTION`` object, or its module (imported on lookup)."""

    def __getitem__(self, name: str) -> Any:
        if name not in MODULES:
            raise KeyError(name)
        module: ModuleType = importlib.import_module(MODULES[name])
        return getattr(module, "REPRODUCTION", module)

    def __iter__(self) -> Iterator[str]:
        return iter(MODULES)

    def __len__(self) -> int:
        return len(MODULES)


REPRODUCTIONS: Mapping[str, Any] = _Registry()

__all__ = ["MODULES", "REPRODUCTIONS"]
