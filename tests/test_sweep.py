"""Parameter sweeps: grids, backends (in-process, process pool, Dask), failed points, resuming,
the derived views (fitted slopes, stability map) and ``zdpin sweep``."""

from __future__ import annotations

import contextlib
import json
import math
import os
import signal
import subprocess
import sys
import time
import warnings
from pathlib import Path
from typing import Any

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from zdpin.cli import main
from zdpin.errors import ConfigError, UnknownNameError, ZdpinWarning
from zdpin.sweep import (
    COLUMN_KINDS,
    COLUMNS,
    PARAM_NAMES,
    TIMING_COLUMNS,
    Grid,
    ResultStore,
    comparable,
    load_grid,
    parse_axis,
    point_key,
    residual_slopes,
    run_sweep,
    stability_map,
)
from zdpin.sweep.cli import grid_from_args
from zdpin.sweep.views import format_stability, plot_residual_vs_tau, plot_stability_map

PNG = b"\x89PNG\r\n\x1a\n"

# Ten short points (0.5 s): newton once (it has no gain), edtzd-k and tdtzd-u at a stable and an
# unstable h, each at two τ; the four h = 2.5 points diverge.
SMALL = {
    "solver": ["newton", "edtzd-k", "tdtzd-u"],
    "h": [0.3, 2.5],
    "tau": [1e-2, 2e-3],
    "duration": 0.5,
}


def table(rows: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """Rows without the timing columns, NaN as None: equal on every backend."""
    return [comparable(r, TIMING_COLUMNS) for r in rows]


@pytest.fixture(scope="module")
def inline_rows() -> list[dict[str, Any]]:
    return run_sweep(SMALL, backend="inline").rows


# -- grids -------------------------------------------------------------------------------------


def test_grid_is_a_product_with_gainless_solvers_once() -> None:
    points = Grid.of(SMALL).points()
    assert len(points) == 2 + 2 * 2 * 2
    assert all(list(p) == list(PARAM_NAMES) for p in points)
    newton = [p for p in points if p["solver"] == "newton"]
    assert [p["h"] for p in newton] == [None, None]
    assert len({point_key(p) for p in points}) == len(points)


def test_point_key_is_stable() -> None:
    a = Grid.of({"tau": 1e-3, "duration": 2, "solver": "edtzd-k", "h": 1}).points()[0]
    b = Grid.of({"h": "1.0", "solver": "edtzd-k", "duration": 2.0, "tau": "0.001"}).points()[0]
    assert point_key(a) == point_key(b)
    assert point_key(a) != point_key({**a, "kappa": 1.0})


def test_parse_axis_values_ranges_and_vectors() -> None:
    assert parse_axis("solver=newton,tdtzd-u") == ("solver", ("newton", "tdtzd-u"))
    assert parse_axis("h=0.5:2.5:5") == ("h", (0.5, 1.0, 1.5, 2.0, 2.5))
    name, taus = parse_axis("tau=1e-3:1e-1:3:log")
    assert name == "tau" and taus == pytest.approx((1e-3, 1e-2, 1e-1))
    assert parse_axis("q0=0.1,0.2,0.3;0,0,1") == ("q0", ([0.1, 0.2, 0.3], [0.0, 0.0, 1.0]))
    assert parse_axis("h=default,0.3") == ("h", (None, 0.3))
    with pytest.raises(UnknownNameError, match="parameters: scenario, robot"):
        parse_axis("taus=1e-3")
    with pytest.raises(ConfigError, match="NAME=V1"):
        parse_axis("tau")
    with pytest.raises(ConfigError, match="must be a number"):
        parse_axis("tau=fast")


def test_bad_points_fail_before_running() -> None:
    with pytest.raises(UnknownNameError, match="available: "):
        run_sweep({"solver": ["tdtzd-x"]}, backend="inline")
    with pytest.raises(ConfigError, match="tau must be"):
        run_sweep({"tau": [-1.0]}, backend="inline")
    with pytest.raises(UnknownNameError, match="known robots"):
        run_sweep({"robot": ["planar7"]}, backend="inline")
    with pytest.raises(ConfigError, match="unknown sweep backend 'ray'; choose one of: inline, process, dask"):
        run_sweep({"tau": [1e-3]}, backend="ray")
    with pytest.raises(ConfigError, match="for --backend dask"):
        run_sweep({"tau": [1e-3]}, backend="process", address="tcp://127.0.0.1:8786")


def test_scenario_points_take_the_preset_runs() -> None:
    s2 = Grid.of({"scenario": "S2"}).points()
    assert [(p["solver"], p["tau"], p["h"]) for p in s2] == [
        ("edtzd-k", 1e-2, 1.0),
        ("edtzd-u", 1e-2, 1.0),
        ("edtzd-k", 1e-3, 1.0),
        ("edtzd-u", 1e-3, 1.0),
    ]
    assert {(p["robot"], p["path"], p["size"], p["duration"], p["kappa"]) for p in s2} == {
        ("planar3", "square", 0.5, 40.0, 0.0)
    }
    assert [p["tau"] for p in Grid.of({"scenario": "s2", "solver": "edtzd-k"}).points()] == [
        1e-2,
        1e-3,
    ]
    s1 = Grid.of({"scenario": "S1", "tau": 1e-2, "duration": 1.0}).points()
    assert [p["solver"] for p in s1] == ["tdtzd-u", "edtzd-u", "edtzd-k", "newton"]
    assert {p["tau"] for p in s1} == {1e-2} and s1[0]["q0"] == pytest.approx(
        [math.pi / 4, math.pi / 12] * 2 + [math.pi / 4]
    )
    with pytest.raises(ConfigError, match="do not give robot"):
        Grid.of({"scenario": "S1", "robot": "planar3"}).points()


def test_grid_file_toml_and_json(tmp_path: Path) -> None:
    (tmp_path / "g.toml").write_text(
        'duration = 0.5\nh = "0.5:1.5:3"\nrecord = { solver = ["newton"] }\n'
        '[[grid]]\nsolver = ["edtzd-k", "edtzd-u"]\n'
        '[[grid]]\nsolver = "newton"\ntau = [1e-2, 1e-3]\n'
    )
    g = load_grid(tmp_path / "g.toml")
    points = g.points()
    assert len(points) == 2 * 3 + 2
    assert [g.records(p) for p in points] == [False] * 6 + [True] * 2
    (tmp_path / "g.json").write_text(json.dumps({"solver": ["edtzd-k"], "h": [0.5, 1.0, 1.5], "duration": 0.5}))
    from_json = {point_key(p) for p in load_grid(tmp_path / "g.json").points()}
    assert from_json == {point_key(p) for p in points if p["solver"] == "edtzd-k"}
    (tmp_path / "g.yaml").write_text("")
    with pytest.raises(ConfigError, match=r"use \.toml or \.json"):
        load_grid(tmp_path / "g.yaml")


# -- backends ----------------------------------------------------------------------------------


def test_failed_points_are_rows_with_their_error(inline_rows: list[dict[str, Any]]) -> None:
    assert len(inline_rows) == 10
    assert all(list(r) == list(COLUMNS) for r in inline_rows)
    bad = [r for r in inline_rows if r["h"] == 2.5]
    assert len(bad) == 4
    for r in bad:
        assert r["status"] == "diverged" and r["error_type"] == "DivergenceError"
        assert "diverged at step" in r["error"] and "outside the stable range" in r["warnings"]
        assert 0 < r["steps"] < 250 and math.isnan(r["steady_residual"])
    for r in inline_rows:
        if r["h"] != 2.5:
            assert r["status"] == "ok" and r["error"] is None and r["error_type"] is None
            assert r["steps"] == round(0.5 / r["tau"])
            for c in (
                "max_error",
                "final_error",
                "steady_residual",
                "max_right_inverse",
                "min_sigma",
            ):
                assert math.isfinite(r[c]) and r[c] > 0, c
            assert r["max_error"] < 0.05 and r["h_used"] == (1.0 if r["solver"] == "newton" else 0.3)


def test_process_pool_gives_the_same_table(inline_rows: list[dict[str, Any]], tmp_path: Path) -> None:
    res = run_sweep(SMALL, tmp_path, backend="process", workers=2)
    assert res.ran == 10 and res.lost == 0 and res.failed == 4
    assert table(res.rows) == table(inline_rows)
    written = json.loads((tmp_path / "results.json").read_text())
    assert table(written) == table(inline_rows)  # NaN is null there


def test_dask_cluster_gives_the_same_table(inline_rows: list[dict[str, Any]], tmp_path: Path) -> None:
    distributed = pytest.importorskip("distributed")  # CI installs zdpin[test], which has it
    with distributed.LocalCluster(
        n_workers=2, threads_per_worker=1, processes=True, host="127.0.0.1", dashboard_address=None
    ) as cluster:
        res = run_sweep(SMALL, tmp_path, backend="dask", address=cluster.scheduler_address)
    assert res.ran == 10 and res.lost == 0
    assert table(res.rows) == table(inline_rows)


def test_the_numba_engine_gives_the_same_table_and_says_so(inline_rows: list[dict[str, Any]], tmp_path: Path) -> None:
    """Through a worker pool: every row as numpy's to rounding (σ_min to its stated 1e-8), engine "numba"."""
    res = run_sweep(SMALL, tmp_path, backend="process", workers=2, engine="numba")
    assert res.ran == 10 and res.failed == 4
    assert {r["engine"] for r in inline_rows} == {"numpy"} and {r["engine"] for r in res.rows} == {"numba"}
    for a, b in zip(table(inline_rows), table(res.rows), strict=True):
        for name, kind in COLUMN_KINDS.items():
            if name == "engine" or name in TIMING_COLUMNS:
                continue
            if kind == "float" and a[name] is not None:
                assert math.isclose(a[name], b[name], rel_tol=1e-8, abs_tol=1e-12), (name, a, b)
            else:
                assert a[name] == b[name], (name, a, b)
    with pytest.raises(ConfigError, match=r"engine must be one of numpy, numba, auto, got 'fast'"):
        run_sweep(SMALL, backend="inline", engine="fast")  # type: ignore[arg-type]


def test_a_stored_row_without_the_engine_column_is_kept(tmp_path: Path) -> None:
    small = {"solver": ["newton"], "tau": [1e-2], "duration": 0.5}
    first = run_sweep(small, tmp_path, backend="inline")
    log = tmp_path / "results.jsonl"
    old = [{k: v for k, v in json.loads(line).items() if k != "engine"} for line in log.read_text().splitlines()]
    log.write_text("".join(json.dumps(r) + "\n" for r in old))  # as a store before the column wrote it
    with warnings.catch_warnings():
        warnings.simplefilter("error", ZdpinWarning)
        again = run_sweep(small, tmp_path, backend="inline")
    assert (again.ran, again.skipped) == (0, 1) and again.rows[0]["engine"] is None
    assert set(again.rows[0]) == set(COLUMNS)
    assert table(again.rows) == [{**r, "engine": None} for r in table(first.rows)]


def test_tables_are_written_as_csv_json_parquet(tmp_path: Path, inline_rows: list[dict[str, Any]]) -> None:
    store = ResultStore(tmp_path)
    files = store.write_tables(inline_rows, COLUMNS, kinds=COLUMN_KINDS)
    assert [f.name for f in files] == ["results.csv", "results.json", "results.parquet"]
    lines = (tmp_path / "results.csv").read_text().splitlines()
    assert lines[0].split(",") == list(COLUMNS) and len(lines) == 1 + len(inline_rows)
    pq = pytest.importorskip("pyarrow.parquet")
    written = pq.read_table(tmp_path / "results.parquet")
    assert written.num_rows == len(inline_rows) and written.column_names == list(COLUMNS)
    # a fixed schema: a column that is empty in this sweep still has its type
    assert str(written.schema.field("gamma").type) == "double"
    assert str(written.schema.field("q0").type) == "list<element: double>"
    assert written.column("max_error").to_pylist()[0] == inline_rows[0]["max_error"]


# -- resuming ----------------------------------------------------------------------------------


def test_resume_skips_finished_points(tmp_path: Path) -> None:
    small = {"solver": ["newton", "edtzd-u"], "tau": [1e-2, 5e-3], "duration": 0.5}
    first = run_sweep(small, tmp_path, backend="inline")
    assert (first.ran, first.skipped) == (4, 0)
    grown = run_sweep({**small, "tau": [1e-2, 5e-3, 2e-3]}, tmp_path, backend="inline")
    assert (grown.ran, grown.skipped) == (2, 4) and len(grown.rows) == 6
    again = run_sweep({**small, "tau": [1e-2, 5e-3, 2e-3]}, tmp_path, backend="inline")
    assert (again.ran, again.skipped) == (0, 6)
    assert table(again.rows) == table(grown.rows)
    # a crash while a row was written leaves a torn last line: it is dropped, that point runs again
    log = tmp_path / "results.jsonl"
    lines = log.read_text().splitlines(keepends=True)
    log.write_text("".join(lines[:-1]) + lines[-1][:40])
    torn = run_sweep({**small, "tau": [1e-2, 5e-3, 2e-3]}, tmp_path, backend="inline")
    assert (torn.ran, torn.skipped) == (1, 5)
    assert table(torn.rows) == table(grown.rows)
    assert len(log.read_text().splitlines()) == 6
    fresh = run_sweep(small, tmp_path, backend="inline", resume=False)
    assert (fresh.ran, fresh.skipped) == (4, 0)


def test_recordings_only_for_the_points_asked_for(tmp_path: Path) -> None:
    grid = Grid.of({"solver": ["newton", "tdtzd-u"], "duration": 0.2}, record={"solver": ["tdtzd-u"]})
    res = run_sweep(grid, tmp_path, backend="inline")
    rec = {r["solver"]: r["recording"] for r in res.rows}
    key = point_key(next(p for p in grid.points() if p["solver"] == "tdtzd-u"))
    assert rec == {"newton": None, "tdtzd-u": f"recordings/{key}.rrd"}
    assert [f.name for f in (tmp_path / "recordings").iterdir()] == [f"{key}.rrd"]


# -- derived views -----------------------------------------------------------------------------

# The solver issue's orders, measured in the closed loop on a smooth path (a circle: the square's
# corners make J̇ jump, which gives O(τ) residuals there). tdtzd-k shows order 2, not 3, in the
# loop: SPEC §2 takes its J̇_k at the commanded θ̇_k, the forward-Euler velocity of [t_k, t_{k+1}],
# which differs from the derivative of the sampled J_k by O(τ) — τJ̇_k is off by O(τ²) (2.1e-6 at
# τ = 1 ms, 2.1e-4 at 10 ms), and that error caps the rule at O(τ²). On exactly sampled J(t) with
# exact J̇ (test_solvers.py) it has order 3. tdtzd-u differentiates the samples and keeps order 3.
ORDERS = {"newton": 1.0, "edtzd-k": 2.0, "edtzd-u": 2.0, "tdtzd-k": 2.0, "tdtzd-u": 3.0}
TAUS = [1e-2, 5e-3, 2e-3, 1e-3]


def test_fitted_slopes_match_the_orders(tmp_path: Path) -> None:
    grid = {"solver": list(ORDERS), "tau": TAUS, "path": "circle", "size": 0.2, "duration": 2.0}
    rows = run_sweep(grid, backend="inline").rows
    assert all(r["status"] == "ok" and not r["warnings"] for r in rows)
    slopes = {e["solver"]: e for e in residual_slopes(rows)}
    assert set(slopes) == set(ORDERS)
    for name, order in ORDERS.items():
        e = slopes[name]
        assert e["points"] == 4 and e["taus"] == TAUS[::-1]
        assert min(e["residuals"]) > 1e-12  # well above roundoff
        assert e["slope"] == pytest.approx(order, abs=0.3), name
    png = plot_residual_vs_tau(list(slopes.values()), tmp_path / "slopes.png")
    assert png.read_bytes()[:8] == PNG


def test_stability_map_over_h(tmp_path: Path) -> None:
    grid = {
        "solver": ["edtzd-u", "tdtzd-u", "newton"],
        "h": [0.5, 1.5, 2.5],
        "tau": 1e-3,
        "duration": 0.5,
    }
    entries = stability_map(run_sweep(grid, backend="inline").rows)
    cells = {(e["solver"], e["h"]): e["diverged"] for e in entries}
    # Euler rules are stable for 0 < h < 2, Taylor rules for 0 < h < 1 (zdpin.solvers.zd)
    assert cells == {
        ("edtzd-u", 0.5): False,
        ("edtzd-u", 1.5): False,
        ("edtzd-u", 2.5): True,
        ("newton", 1.0): False,
        ("tdtzd-u", 0.5): False,
        ("tdtzd-u", 1.5): True,
        ("tdtzd-u", 2.5): True,
    }
    text = format_stability(entries)
    assert text.splitlines()[0].split() == ["h", "0.5", "1", "1.5", "2.5"]
    assert text.splitlines()[3].split()[:1] + text.splitlines()[3].split()[-2:] == [
        "tdtzd-u",
        "div",
        "div",
    ]
    assert plot_stability_map(entries, tmp_path / "map.png").read_bytes()[:8] == PNG


# -- command line ------------------------------------------------------------------------------


def test_cli_sweep(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "out"
    argv = [
        "sweep",
        "--param",
        "solver=newton,edtzd-k",
        "--param",
        "tau=1e-2,5e-3",
        "--param",
        "h=0.5,2.5",
        "--param",
        "duration=0.5",
        "--backend",
        "inline",
        "--out",
        str(out),
        "--no-progress",
    ]
    assert main(argv) == 0
    text = capsys.readouterr().out
    assert "6 points: 6 run, 0 already done (skipped), 2 failed" in text
    assert "fitted log-log slopes" in text and "stability map" in text
    for name in (
        "results.csv",
        "results.json",
        "results.parquet",
        "results.jsonl",
        "slopes.csv",
        "residual_vs_tau.png",
        "stability.csv",
        "stability.png",
    ):
        assert (out / name).is_file(), name
    assert main(argv) == 0
    assert "6 points: 0 run, 6 already done (skipped)" in capsys.readouterr().out
    rows = json.loads((out / "results.json").read_text())
    assert {r["engine"] for r in rows} == {"numpy"}  # the default
    assert main([*argv[:-2], str(tmp_path / "numba"), "--no-progress", "--engine", "numba"]) == 0
    rows = json.loads((tmp_path / "numba" / "results.json").read_text())
    assert {r["engine"] for r in rows if r["status"] == "ok"} == {"numba"}


def test_cli_sweep_grid_file_on_a_local_dask_cluster(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    pytest.importorskip("distributed")
    (tmp_path / "grid.json").write_text(json.dumps({"solver": ["edtzd-k"], "duration": 0.3}))
    argv = [
        "sweep",
        str(tmp_path / "grid.json"),
        "--param",
        "tau=1e-2,5e-3",
        "--backend",
        "dask",
        "--workers",
        "1",
        "--out",
        str(tmp_path / "out"),
        "--no-progress",
    ]
    assert main(argv) == 0
    assert "2 points: 2 run" in capsys.readouterr().out


def exit_code(argv: list[str]) -> int | str | None:
    try:
        return main(argv)
    except SystemExit as exc:  # argparse's own usage errors
        return exc.code


def test_cli_sweep_usage_errors(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert exit_code(["sweep", "--out", str(tmp_path)]) == 2
    assert "give a grid file" in capsys.readouterr().err
    assert exit_code(["sweep", "--param", "solvr=newton", "--out", str(tmp_path)]) == 2
    assert "unknown sweep parameter 'solvr'" in capsys.readouterr().err
    assert exit_code(["sweep", "--param", "tau=1e-3", "--backend", "ray", "--out", str(tmp_path)]) == 2
    assert not any(tmp_path.iterdir())  # nothing ran


def test_cli_record_option_selects_points() -> None:
    grid = grid_from_args(None, ["solver=newton,tdtzd-u", "tau=1e-2,1e-3"], ["solver=tdtzd-u", "tau=1e-3"])
    assert [(p["solver"], p["tau"]) for p in grid.points() if grid.records(p)] == [("tdtzd-u", 1e-3)]
    everything = grid_from_args(None, ["solver=newton,tdtzd-u"], ["all"])
    assert all(everything.records(p) for p in everything.points())


# -- issue 18: resumed rows are validated (item 11), the class: sweep resume rows ----------------------------

TWO = {"solver": ["newton", "pinv"], "tau": 1e-2, "duration": 0.2}


def test_resume_skips_and_warns_on_bad_rows(tmp_path: Path) -> None:
    """A log line with only a real key (was KeyError: 'status') or ``"steps": "x"`` (was ArrowInvalid) is
    skipped with a warning naming the line; its point runs again and the tables are complete."""
    first = run_sweep(TWO, tmp_path, backend="inline")
    good = [json.loads(line) for line in (tmp_path / "results.jsonl").read_text().splitlines()]
    keys = [r["key"] for r in good]
    lines = [json.dumps({"key": keys[0]}), json.dumps({**good[1], "steps": "x"})]
    (tmp_path / "results.jsonl").write_text("\n".join(lines) + "\n")
    with pytest.warns(ZdpinWarning) as caught:
        again = run_sweep(TWO, tmp_path, backend="inline")
    text = " ".join(str(w.message) for w in caught)
    assert "line 1" in text and "missing" in text and "line 2" in text and "steps must be" in text, text
    assert again.skipped == 0 and again.ran == 2
    assert table(again.rows) == table(first.rows)
    assert len(json.loads((tmp_path / "results.json").read_text())) == 2


def test_resume_rejects_a_row_whose_parameters_are_not_its_key(tmp_path: Path) -> None:
    run_sweep(TWO, tmp_path, backend="inline")
    rows = [json.loads(line) for line in (tmp_path / "results.jsonl").read_text().splitlines()]
    rows[0]["tau"] = 0.5  # the row says it ran another point than its key
    (tmp_path / "results.jsonl").write_text("".join(json.dumps(r) + "\n" for r in rows))
    with pytest.warns(ZdpinWarning, match="its parameters give key"):
        again = run_sweep(TWO, tmp_path, backend="inline")
    assert again.skipped == 1 and again.ran == 1 and all(r["tau"] == 1e-2 for r in again.rows)


_JSON = st.recursive(
    st.none() | st.booleans() | st.integers(-3, 3) | st.floats(allow_nan=True) | st.text(max_size=3),
    lambda inner: st.lists(inner, max_size=2) | st.dictionaries(st.text(max_size=2), inner, max_size=2),
    max_leaves=4,
)


@pytest.fixture(scope="module")
def logged_rows(tmp_path_factory: pytest.TempPathFactory) -> list[dict[str, Any]]:
    folder = tmp_path_factory.mktemp("logged")
    run_sweep(TWO, folder, backend="inline")
    return [json.loads(line) for line in (folder / "results.jsonl").read_text().splitlines()]


@settings(max_examples=80, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(data=st.data())
def test_resumed_rows_property(
    tmp_path_factory: pytest.TempPathFactory, logged_rows: list[dict[str, Any]], data: Any
) -> None:
    """Property: whatever a log line holds (a column dropped, or replaced by any JSON value), loading it
    never raises; a row kept is valid for every column, and the tables can be written from it."""
    from zdpin.sweep.store import row_problem

    row = dict(data.draw(st.sampled_from(logged_rows)))
    column = data.draw(st.sampled_from(sorted(row)))
    if data.draw(st.booleans()):
        del row[column]
    else:
        row[column] = data.draw(_JSON)
    folder = tmp_path_factory.mktemp("fuzz")
    store = ResultStore(folder)
    store.log.write_text(json.dumps(row, allow_nan=True) + "\n")
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        loaded = store.load(COLUMN_KINDS)
    if loaded:
        (kept,) = loaded.values()
        assert row_problem(kept, COLUMN_KINDS) is None
        store.write_tables(list(loaded.values()), COLUMNS, kinds=COLUMN_KINDS)  # pyarrow takes it
    else:
        assert any(issubclass(w.category, ZdpinWarning) for w in caught)


# -- issue 18: SIGTERM during a process-pool sweep (item 15) -------------------------------------------------


def _descendants(pid: int) -> set[int]:
    out: set[int] = set()
    todo = [pid]
    while todo:
        p = todo.pop()
        for task in Path(f"/proc/{p}/task").glob("*"):
            with contextlib.suppress(OSError):
                kids = [int(x) for x in (task / "children").read_text().split()]
                todo += [k for k in kids if k not in out]
                out.update(kids)
    return out


def _alive(pid: int) -> bool:
    try:
        return Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0] != "Z"
    except FileNotFoundError:
        return False


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="reads /proc")
def test_sigterm_writes_the_tables_and_stops_the_workers(tmp_path: Path) -> None:
    """The tables hold the points done; no worker (nor the resource tracker) survives to hold the pipes:
    ``communicate()`` returns (it hung for 12 minutes)."""
    argv = [sys.executable, "-m", "zdpin", "sweep", "--param", "solver=newton,pinv,tdtzd-u,edtzd-u"]
    argv += ["--param", "tau=1e-3,5e-4,2.5e-4", "--param", "duration=20", "--workers", "2"]
    argv += ["--out", str(tmp_path), "--no-progress"]
    proc = subprocess.Popen(argv, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    workers: set[int] = set()
    try:
        log = tmp_path / "results.jsonl"
        deadline = time.monotonic() + 120
        while not (log.is_file() and log.read_text().count("\n") >= 1) and proc.poll() is None:
            assert time.monotonic() < deadline, "no point finished in 120 s"
            time.sleep(0.05)
        workers = _descendants(proc.pid)
        assert len(workers) >= 2, workers  # the two pool workers (and the resource tracker)
        proc.send_signal(signal.SIGTERM)
        _, err = proc.communicate(timeout=60)
        assert proc.returncode == 128 + signal.SIGTERM, err
        assert "terminated by SIGTERM" in err and "Traceback" not in err, err
        done = [json.loads(line) for line in log.read_text().splitlines()]
        assert 1 <= len(done) < 12
        table_rows = json.loads((tmp_path / "results.json").read_text())
        assert sorted(r["key"] for r in table_rows) == sorted(r["key"] for r in done)
        assert (tmp_path / "results.csv").read_text().count("\n") == len(done) + 1
        deadline = time.monotonic() + 20
        while any(_alive(p) for p in workers) and time.monotonic() < deadline:
            time.sleep(0.05)
        assert not [p for p in workers if _alive(p)], "workers outlived the sweep"
    finally:  # a failed test leaves nothing running: the processes it started, by their ids
        workers |= _descendants(proc.pid) if proc.poll() is None else set()
        if proc.poll() is None:
            proc.kill()
            proc.communicate(timeout=30)
        for p in workers:
            if _alive(p):
                os.kill(p, signal.SIGKILL)


@pytest.mark.skipif(not hasattr(signal, "SIGHUP"), reason="POSIX signals")
def test_signal_gate_raises_then_holds() -> None:
    """SIGTERM/SIGHUP raise Terminated; once held (the tables being written) they wait for the block's end."""
    from zdpin.sweep.runner import Terminated, terminate_as_interrupt

    before = signal.getsignal(signal.SIGTERM)
    with pytest.raises(Terminated) as info, terminate_as_interrupt():
        os.kill(os.getpid(), signal.SIGTERM)
        time.sleep(5)  # interrupted by the handler at once
    assert info.value.signum == signal.SIGTERM
    done = []
    with pytest.raises(Terminated) as info, terminate_as_interrupt() as gate:
        gate.hold()
        os.kill(os.getpid(), signal.SIGHUP)
        done.append("tables written")  # not cut short
    assert done == ["tables written"] and info.value.signum == signal.SIGHUP
    assert signal.getsignal(signal.SIGTERM) == before
