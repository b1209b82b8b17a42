"""The benchmark table: one :class:`Row` per figure, printed as text or Markdown."""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

from zdpin_bench.harness import median, median_ratio, ratio_spread

HEAD = ["item", "case", "measured", "reference", "ratio", "target", "met?"]


@dataclass
class Row:
    """One line of the table.

    ``measured``/``reference`` are numbers in ``unit`` (or text); ``spread`` is the relative spread of
    the repeats behind ``ratio`` (half the range over the median), shown with ``--spread``.
    """

    item: str
    case: str
    measured: float | str
    reference: float | str | None
    unit: str
    ratio: float | None = None
    target: str = "—"
    met: bool | None = None
    spread: float | None = None
    raw: dict[str, Any] = field(default_factory=dict)


def ratio_row(
    item: str,
    case: str,
    a: Sequence[float],
    b: Sequence[float],
    target: str = "—",
    limit: float | None = None,
    unit: str = "µs",
    scale: float = 1e6,
) -> Row:
    """A row of ``a`` against ``b``, times per repeat [s] shown in ``unit`` (``scale`` × s).

    Their medians, the median of the per-repeat ratios, its spread, and whether it is ≤ ``limit``.
    """
    ratio = median_ratio(a, b)
    return Row(
        item,
        case,
        scale * median(a),
        scale * median(b),
        unit,
        ratio,
        target,
        None if limit is None else ratio <= limit,
        ratio_spread(a, b),
    )


def _fmt_value(v: float | str | None, unit: str) -> str:
    if v is None:
        return "—"
    if isinstance(v, str):
        return v
    if not math.isfinite(v):
        return "nan"
    if unit == "m":
        return f"{v:.2e} m"
    if unit == "MB":
        return f"{v:.0f} MB"
    if unit in ("s", "µs"):
        return f"{v:.3g} {unit}"
    return f"{v:.3g} {unit}".strip()


def _cells(r: Row, spread: bool) -> list[str]:
    ratio = "—" if r.ratio is None else f"{r.ratio:.3g}×"
    met = "—" if r.met is None else ("yes" if r.met else "**no**")
    cells = [r.item, r.case, _fmt_value(r.measured, r.unit), _fmt_value(r.reference, r.unit), ratio]
    if spread:
        cells.append("—" if r.spread is None else f"±{100 * r.spread:.0f} %")
    return [*cells, r.target, met]


def table(rows: Sequence[Row], markdown: bool, spread: bool = False) -> str:
    """The rows as a Markdown table or an aligned text table (with a spread column if asked)."""
    head = [*HEAD[:5], "spread", *HEAD[5:]] if spread else HEAD
    cells = [_cells(r, spread) for r in rows]
    if markdown:
        lines = ["| " + " | ".join(head) + " |", "|" + "|".join("---" for _ in head) + "|"]
        lines += ["| " + " | ".join(c) + " |" for c in cells]
        return "\n".join(lines)
    plain = [[c.replace("**", "") for c in row] for row in cells]
    widths = [max(len(h), *(len(row[i]) for row in plain)) for i, h in enumerate(head)]
    fmt = "  ".join(f"{{:<{w}}}" for w in widths)
    return "\n".join([fmt.format(*head), fmt.format(*("-" * w for w in widths)), *(fmt.format(*r) for r in plain)])
