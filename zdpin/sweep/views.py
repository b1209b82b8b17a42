"""Derived views of a sweep's rows: residual vs τ with fitted log–log slopes, stability map in h.

Both are tables (lists of flat dicts, written like the results) and PNG plots (matplotlib with
the Agg backend, imported only when a plot is drawn).

- :func:`residual_slopes`: for each model (every parameter but τ fixed) the least-squares line
  log10(r) = p log10(τ) + c through its runs, r the steady-state residual (max ‖J X − I‖ over the
  second half of the run); p estimates the order of the model, shown beside the order the model
  declares (its ``order`` trait, see ``docs/theory.md#orders``).
- :func:`stability_map`: max ‖ε‖ and the diverged flag of every run over h × solver, with each
  model's stable interval of h (its ``stable_h`` trait: computed from the characteristic
  polynomial for the ZeaD models, which refuse an h outside it: ``refused`` cells).
"""

from __future__ import annotations

import json
import math
import os
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from zdpin.io import atomic_open
from zdpin.plots import pyplot
from zdpin.sweep.grid import PARAM_NAMES

Row = Mapping[str, Any]


def _traits(solver: str) -> Any:
    """The solver's traits, or None for a name the registry does not know (an old store)."""
    from zdpin.errors import UnknownNameError
    from zdpin.solvers import solver_class

    try:
        return solver_class(solver).traits
    except UnknownNameError:
        return None


def declared_order(solver: str) -> float | None:
    """The residual order the model declares (None: no order, or an unknown name)."""
    t = _traits(solver)
    return None if t is None else t.order


def stable_interval(solver: str) -> list[float] | None:
    """The model's stable interval of h as [lo, hi] (None: no bound, or an unknown name)."""
    t = _traits(solver)
    return None if t is None or t.stable_h is None else [float(t.stable_h[0]), float(t.stable_h[1])]


def varying_params(rows: Sequence[Row], exclude: Sequence[str] = (), given: Sequence[str] = ()) -> list[str]:
    """The parameters that, with ``given``, tell ``rows`` apart (``exclude`` left out).

    Those that vary, in :data:`PARAMS` order, less those the ones before determine (a
    scenario's robot, q0 and path vary with the scenario: only ``scenario`` is kept).
    """
    kept = list(given)
    for name in PARAM_NAMES:
        if name in exclude or name in kept:
            continue
        values: dict[str, set[str]] = {}
        for r in rows:
            values.setdefault(json.dumps([r[k] for k in kept]), set()).add(json.dumps(r[name]))
        if any(len(v) > 1 for v in values.values()):
            kept.append(name)
    return kept[len(given) :]


def _finite(x: Any) -> bool:
    return isinstance(x, (int, float)) and math.isfinite(x)


def loglog_slope(x: Sequence[float], y: Sequence[float]) -> tuple[float, float]:
    """Least-squares (slope, intercept) of log10(y) against log10(x)."""
    p = np.polyfit(np.log10(np.asarray(x, dtype=float)), np.log10(np.asarray(y, dtype=float)), 1)
    return float(p[0]), float(p[1])


def residual_slopes(rows: Sequence[Row], column: str = "steady_residual") -> list[dict[str, Any]]:
    """The fitted log–log slope of ``column`` against τ per model.

    A model is a group of rows equal in every parameter but τ; only ``ok`` rows with a finite,
    positive value count, and a group needs two τ values or more.

    Returns:
        One entry per model: ``solver``, the other parameters that differ between models,
        ``points``, ``taus``, ``residuals`` (in increasing τ), ``slope``, ``intercept`` and
        ``order`` (the declared residual order, None when the model has none).
    """
    ok = [r for r in rows if r["status"] == "ok" and _finite(r[column]) and r[column] > 0]
    others = varying_params(ok, ("tau",), ("solver",))
    groups: dict[str, list[Row]] = {}
    for r in ok:
        groups.setdefault(json.dumps([r[n] for n in PARAM_NAMES if n != "tau"]), []).append(r)
    out = []
    for members in groups.values():
        members = sorted(members, key=lambda r: r["tau"])
        taus = [r["tau"] for r in members]
        if len(set(taus)) < 2:
            continue
        values = [r[column] for r in members]
        slope, intercept = loglog_slope(taus, values)
        first = members[0]
        out.append(
            {
                "solver": first["solver"],
                **{n: first[n] for n in others},
                "points": len(members),
                "taus": taus,
                "residuals": values,
                "slope": slope,
                "intercept": intercept,
                "order": declared_order(first["solver"]),
            }
        )
    return out


def stability_map(rows: Sequence[Row], column: str = "max_error") -> list[dict[str, Any]]:
    """Every run with a gain over h × solver: its ``column``, status and diverged flag.

    h is the solver's own (``h_used``: h = τγ when the grid sets γ; 1 for ``newton``); solvers
    without a gain are left out. Runs a model refused because h is outside its stable interval
    are kept with status ``refused`` and the h of the point. Other parameters that differ between
    rows are kept as columns; ``stable_h`` is the model's interval ([lo, hi] or None).
    """
    runs = [_with_h(r) for r in rows if r.get("h_used") is not None or _refused(r)]
    others = varying_params(runs, ("h", "gamma"), ("solver",))
    out = [
        {
            "solver": r["solver"],
            **{n: r[n] for n in others},
            "h": r["h_used"],
            "status": r["status"],
            "diverged": r["status"] == "diverged",
            column: r[column],
            "steady_residual": r["steady_residual"],
            "stable_h": stable_interval(r["solver"]),
        }
        for r in runs
    ]
    return sorted(out, key=lambda e: (json.dumps([e[n] for n in others]), e["solver"], e["h"]))


def _refused(r: Row) -> bool:
    return r.get("status") == "failed" and "outside the stable interval" in str(r.get("error") or "")


def _with_h(r: Row) -> Row:
    if not _refused(r):
        return r
    h = r.get("h")
    if h is None and r.get("gamma") is not None:
        h = r["gamma"] * r["tau"]
    return {**r, "h_used": h, "status": "refused"}


def _label(entry: Mapping[str, Any], skip: Sequence[str]) -> str:
    extra = [f"{k}={_short(v)}" for k, v in entry.items() if k not in skip]
    return entry["solver"] + (f" ({', '.join(extra)})" if extra else "")


def _interval_label(entry: Mapping[str, Any], skip: Sequence[str]) -> str:
    """The row label of a stability map: the model, its other settings, its stable interval."""
    iv = entry.get("stable_h")
    return _label(entry, skip) + (f" [{iv[0]:g}<h<{iv[1]:.3g}]" if iv else "")


def _short(v: Any) -> str:
    return f"{v:g}" if isinstance(v, float) else str(v)


_SLOPE_KEYS = ("solver", "points", "taus", "residuals", "slope", "intercept", "order")
_MAP_KEYS = ("solver", "h", "status", "diverged", "max_error", "steady_residual", "stable_h")


def format_slopes(entries: Sequence[Mapping[str, Any]]) -> str:
    """The slopes as a text table, beside each model's declared order."""
    lines = [f"{'model':<34} {'points':>6} {'residual at tau_min':>20} {'at tau_max':>11} {'slope':>6} {'order':>6}"]
    for e in entries:
        order = e.get("order")
        lines.append(
            f"{_label(e, _SLOPE_KEYS):<34} {e['points']:>6} {e['residuals'][0]:>20.3e} "
            f"{e['residuals'][-1]:>11.3e} {e['slope']:>6.2f} {'-' if order is None else f'{order:g}':>6}"
        )
    return "\n".join(lines)


def _cell(e: Mapping[str, Any], column: str) -> str:
    if e["status"] != "ok":
        return {"diverged": "div", "singular": "sing", "refused": "refused"}.get(e["status"], "fail")
    return f"{e[column]:.1e}" if _finite(e[column]) else "nan"


def has_map(entries: Sequence[Mapping[str, Any]]) -> bool:
    """Whether a stability map shows something: a solver (other settings equal) at two h or more."""
    labels, hs, cells = _map_grid(entries, "max_error")
    return any(sum((lab, h) in cells for h in hs) > 1 for lab in labels)


def _map_grid(
    entries: Sequence[Mapping[str, Any]], column: str
) -> tuple[list[str], list[float], dict[tuple[str, float], Any]]:
    skip = (*_MAP_KEYS, column)
    labels = list(dict.fromkeys(_interval_label(e, skip) for e in entries))
    hs = sorted({e["h"] for e in entries})
    cells = {(_interval_label(e, skip), e["h"]): e for e in entries}
    return labels, hs, cells


def format_stability(entries: Sequence[Mapping[str, Any]], column: str = "max_error") -> str:
    """The stability map as text: one line per model with its stable interval, one column per h.

    Cells: ``column`` for a run that finished, ``div`` diverged, ``refused`` (h outside the
    model's interval), ``sing`` stopped at a singularity, ``fail`` any other failure.
    """
    labels, hs, cells = _map_grid(entries, column)
    w = max([len(s) for s in labels] + [6])
    lines = [f"{'h':<{w}} " + " ".join(f"{h:>8g}" for h in hs)]
    for lab in labels:
        lines.append(
            f"{lab:<{w}} " + " ".join(f"{_cell(cells[lab, h], column) if (lab, h) in cells else '':>8}" for h in hs)
        )
    return "\n".join(lines)


def _save(fig: Any, path: str | os.PathLike[str]) -> Path:
    with atomic_open(path, "wb") as fh:
        fig.savefig(fh, format="png", dpi=120)
    pyplot().close(fig)
    return Path(path)


def plot_residual_vs_tau(
    entries: Sequence[Mapping[str, Any]],
    path: str | os.PathLike[str],
    title: str = "steady-state residual vs tau",
) -> Path:
    """Log–log plot of the residual against τ per model, its fitted slope in the legend (PNG)."""
    plt = pyplot()
    fig, ax = plt.subplots(figsize=(7, 5), constrained_layout=True)
    for e in entries:
        order = e.get("order")
        (line,) = ax.loglog(
            e["taus"],
            e["residuals"],
            "o",
            label=f"{_label(e, _SLOPE_KEYS)}: slope {e['slope']:.2f}"
            + ("" if order is None else f" (order {order:g})"),
        )
        t = np.geomspace(min(e["taus"]), max(e["taus"]), 20)
        ax.loglog(t, 10 ** (e["slope"] * np.log10(t) + e["intercept"]), "-", color=line.get_color(), lw=1)
    ax.set(xlabel="τ [s]", ylabel="max ‖J X − I‖ over t ≥ T/2", title=title)
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=8)
    return _save(fig, path)


def _column_position(hs: Sequence[float], value: float) -> float | None:
    """Where ``value`` falls on a categorical axis of sorted ``hs`` (None: outside their span)."""
    for i in range(len(hs) - 1):
        if hs[i] <= value <= hs[i + 1]:
            return i + (value - hs[i]) / (hs[i + 1] - hs[i])
    return None


def plot_stability_map(
    entries: Sequence[Mapping[str, Any]],
    path: str | os.PathLike[str],
    column: str = "max_error",
    title: str = "stability map: max ||e|| over h",
) -> Path:
    """Heat map of log10 ``column`` over h × solver, PNG; diverged cells ×, refused ○, other failures !.

    Each model's row carries its stable interval in the label and a red bar where h crosses the
    interval's upper end (between the two h columns it falls between).
    """
    plt = pyplot()
    labels, hs, cells = _map_grid(entries, column)
    Z = np.full((len(labels), len(hs)), np.nan)
    for (lab, h), e in cells.items():
        if e["status"] == "ok" and _finite(e[column]) and e[column] > 0:
            Z[labels.index(lab), hs.index(h)] = math.log10(e[column])
    fig, ax = plt.subplots(figsize=(1.2 + 0.7 * len(hs), 1.2 + 0.45 * len(labels)), constrained_layout=True)
    ax.set_facecolor("0.8")
    im = ax.imshow(np.ma.masked_invalid(Z), aspect="auto", cmap="viridis")
    for (lab, h), e in cells.items():
        if e["status"] != "ok":
            ax.text(
                hs.index(h),
                labels.index(lab),
                {"diverged": "×", "refused": "○"}.get(e["status"], "!"),
                ha="center",
                va="center",
                color="k",
            )
    for lab in labels:
        iv = next((e.get("stable_h") for (la, _), e in cells.items() if la == lab), None)
        x = _column_position(hs, iv[1]) if iv else None
        if x is not None:
            y = labels.index(lab)
            ax.plot([x, x], [y - 0.5, y + 0.5], color="red", lw=2)
    ax.set_xticks(range(len(hs)), [f"{h:g}" for h in hs])
    ax.set_yticks(range(len(labels)), labels)
    ax.set(xlabel="h = τγ", title=title)
    fig.colorbar(im, ax=ax, label=f"log10 {column}")
    return _save(fig, path)
