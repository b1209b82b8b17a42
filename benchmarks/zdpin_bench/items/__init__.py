"""The benchmark items, one module each, numbered as in the table.

An item module defines:

- ``NUMBER`` (int) and ``TITLE`` (str): its number and one line on what it measures;
- ``available() -> str | None``: None when it can run here, else the reason it is skipped (a zdpin
  feature or a peer that this installation lacks), printed with the table;
- ``run(bench, quick) -> list[Row]``: its rows, measured with the :class:`~zdpin_bench.harness.Bench`.

To add an item, write the module and list it in :data:`MODULES`.
"""

from __future__ import annotations

import importlib
from types import ModuleType

#: Item modules in table order (numbers 1–8 are the original table, 9– the hooks for new features).
MODULES = (
    "solver_cost",
    "floor",
    "recording",
    "peers",
    "paper",
    "scaling",
    "memory",
    "startup",
    "controller",
    "second_order",
    "zead",
    "pink_lookahead",
    "kernel",
    "panda_models",
)


def items() -> dict[int, ModuleType]:
    """Every item module by its number."""
    found: dict[int, ModuleType] = {}
    for name in MODULES:
        module = importlib.import_module(f"zdpin_bench.items.{name}")
        number = module.NUMBER
        if number in found:
            raise RuntimeError(f"items {found[number].__name__} and {module.__name__} share number {number}")
        found[number] = module
    return dict(sorted(found.items()))
