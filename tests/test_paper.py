"""``zdpin paper`` beyond the chapter: S1 and S2 under the second-order joint update."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from zdpin.cli import main
from zdpin.scenarios import SCENARIOS, JointUpdate, results_table, run_scenario


def _max_errors(joint_update: JointUpdate, solvers: list[str] | None = None) -> dict[str, float]:
    return {r.spec.solver: r.result.max_error for r in run_scenario("S1", solvers, joint_update=joint_update)}


def test_second_order_update_shows_the_chapters_ordering_in_s1() -> None:
    """S1 at the chapter's settings (τ = 1 ms, h = 0.3, Newton h = 1, κ = 0), the joint update the only change."""
    stated = {r.solver: r.chapter_max_error for r in SCENARIOS["S1"].runs}
    bound = stated["tdtzd-u"]  # the chapter's bound for its main model (2e-5 m)
    assert bound is not None
    second = _max_errors("second-order")
    assert set(second) == set(stated)
    assert second["tdtzd-u"] < bound
    assert second["edtzd-u"] > second["tdtzd-u"]  # the Euler-type model above the Taylor-type one
    assert second["newton"] > 10 * max(second["tdtzd-u"], second["edtzd-u"])  # Newton well above both
    euler = _max_errors("euler", ["tdtzd-u"])
    assert euler["tdtzd-u"] > bound  # under the chapter's Euler update the bound is not met


def test_a_joint_update_column_only_beyond_the_chapter() -> None:
    chapter = {
        "scenario": "S1",
        "solver": "tdtzd-u",
        "tau": 1e-3,
        "h": 0.3,
        "kappa": 0.0,
        "joint_update": "euler",
        "max_error": 7.4e-4,
        "final_error": 7.4e-4,
        "chapter_max_error": 2e-5,
        "chapter_relation": "<",
        "chapter_note": "",
        "wall_time_s": 0.25,
    }
    beyond = {**chapter, "joint_update": "second-order", "max_error": 8.8e-7}
    plain = results_table([chapter])
    assert "joint update" not in plain and "euler" not in plain
    table = results_table([beyond], markdown=True, compare=[chapter])
    head, _, row = table.splitlines()
    assert "| joint update |" in head and r"max \|\|e\|\| euler [m]" in head
    assert "| second-order | 8.8e-07 | < 2e-05 | 0.00074 |" in row


def test_paper_adds_the_second_order_rows_after_the_chapters_table(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out_json = tmp_path / "paper.json"
    assert main(["paper", "--markdown", "--json", str(out_json), "--no-progress"]) == 0
    out = capsys.readouterr().out
    records = json.loads(out_json.read_text())
    chapter = [r for r in records if r["joint_update"] == "euler"]
    beyond = [r for r in records if r["joint_update"] == "second-order"]
    assert len(chapter) == len(beyond) == sum(len(sc.runs) for sc in SCENARIOS.values())
    assert records == chapter + beyond  # the chapter's rows first, in the chapter's order
    same = ("scenario", "solver", "tau", "h", "kappa", "duration", "steps", "chapter_max_error", "chapter_relation")
    assert [[r[k] for k in same] for r in beyond] == [[r[k] for k in same] for r in chapter]
    assert all(b["max_error"] < c["max_error"] for b, c in zip(beyond, chapter, strict=True) if b["solver"] != "newton")
    first, second = out.split("beyond the chapter")
    assert first.strip() == results_table(chapter, markdown=True)  # the chapter's table, as it was
    assert "| joint update |" not in first and second.count("| second-order |") == len(beyond)
    for table in (first, second):  # every row has as many cells as the head (a "|" in a cell is escaped)
        rows = [line for line in table.splitlines() if line.startswith("|")]
        assert len({line.replace("\\|", "").count("|") for line in rows}) == 1 and len(rows) == len(chapter) + 2


def test_paper_on_the_compiled_engine_gives_the_same_figures(tmp_path: Path) -> None:
    files = {engine: tmp_path / f"{engine}.json" for engine in ("numpy", "numba")}
    for engine, file in files.items():
        assert main(["paper", "--engine", engine, "--json", str(file), "--no-progress"]) == 0
    numpy_records, numba_records = (json.loads(file.read_text()) for file in files.values())
    assert {r["engine"] for r in numpy_records} == {"numpy"} and {r["engine"] for r in numba_records} == {"numba"}
    assert len(numba_records) == len(numpy_records) == 2 * sum(len(sc.runs) for sc in SCENARIOS.values())
    for a, b in zip(numpy_records, numba_records, strict=True):  # both tables, both processes
        same = ("scenario", "solver", "joint_update", "steps", "status")
        assert [a[k] for k in same] == [b[k] for k in same]
        assert abs(b["max_error"] - a["max_error"]) < 1e-12 and abs(b["final_error"] - a["final_error"]) < 1e-12


def test_paper_runs_auto_unless_told_and_run_numpy() -> None:
    """`zdpin paper`: its 336,000 steps in one process gain from the kernels; a single run starts sooner on numpy."""
    from zdpin.cli.parser import build_parser

    parser = build_parser()
    assert parser.parse_args(["paper"]).engine == "auto" and parser.parse_args(["run"]).engine == "numpy"
    assert parser.parse_args(["paper", "--engine", "numpy"]).engine == "numpy"


def test_on_one_core_the_second_table_runs_in_this_process(monkeypatch: pytest.MonkeyPatch) -> None:
    from zdpin.cli import paper

    monkeypatch.setattr(paper.os, "sched_getaffinity", lambda pid: {0}, raising=False)
    calls: list[int] = []

    def work() -> list[dict[str, object]]:
        calls.append(1)
        return [{"pid": paper.os.getpid()}]

    with paper._beside(work) as result:
        assert result is work and not calls  # nothing started before it is asked for
        assert result() == [{"pid": paper.os.getpid()}]
