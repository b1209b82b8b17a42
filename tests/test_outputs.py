"""Output files (zdpin.io and the CLI's outputs): every kind of path, full disks, 0- and 1-sample exports."""

from __future__ import annotations

import contextlib
import dataclasses
import errno
import io
import json
import os
import stat
import subprocess
import sys
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from zdpin.cli import main
from zdpin.control import RunOptions, RunResult, run
from zdpin.errors import SingularityError, ZdpinWarning
from zdpin.io import (
    EXPORT_FORMATS,
    OutputPathError,
    OutputWriteError,
    atomic_open,
    export_timeseries,
    output_target,
    timeseries,
    write_json,
)
from zdpin.paths import make_path
from zdpin.robot import Robot

SHORT = ["--duration", "0.2", "--no-progress"]
ROOT = os.geteuid() == 0 if hasattr(os, "geteuid") else False


def _device(folder: Path, name: str = "full") -> Path:
    """A character device in ``folder``: a node like /dev/full (root), else a FIFO (also not a regular file)."""
    p = folder / name
    if ROOT:
        os.mknod(p, 0o666 | stat.S_IFCHR, os.makedev(1, 7))  # /dev/full's numbers, in the test's own folder
    else:
        os.mkfifo(p)
    return p


def _is_special(p: Path) -> bool:
    mode = p.lstat().st_mode
    return stat.S_ISCHR(mode) or stat.S_ISFIFO(mode)


# -- every kind of path (the class of item 2) ------------------------------------------------------------

KINDS = (
    "missing",  # a new file in an existing folder
    "regular",  # an existing file
    "no-folder",  # a file in a folder that does not exist
    "folder",
    "device",
    "fifo",
    "link",  # a symlink to an existing file
    "link-chain",  # a symlink to a symlink to a file
    "link-dangling",  # a symlink to a missing file in an existing folder
    "link-dangling-folder",  # a symlink to a file in a missing folder
    "link-folder",
    "link-device",
    "link-loop",
    "empty",
    "blank",
)
GOOD = {"missing", "regular", "link", "link-chain", "link-dangling"}


def _make(kind: str, d: Path, ext: str = ".out") -> tuple[str, Path | None]:
    """Create a path of ``kind`` in ``d``; return the path as given and the file that must end up written."""
    target = d / f"target{ext}"
    if kind == "missing":
        return str(d / f"new{ext}"), d / f"new{ext}"
    if kind == "regular":
        (d / f"old{ext}").write_text("old")
        return str(d / f"old{ext}"), d / f"old{ext}"
    if kind == "no-folder":
        return str(d / "nope" / f"x{ext}"), None
    if kind == "folder":
        (d / f"dir{ext}").mkdir()
        return str(d / f"dir{ext}"), None
    if kind == "device":
        return str(_device(d)), None
    if kind == "fifo":
        os.mkfifo(d / f"pipe{ext}")
        return str(d / f"pipe{ext}"), None
    if kind == "empty":
        return "", None
    if kind == "blank":
        return "   ", None
    link = d / f"link{ext}"
    if kind == "link":
        target.write_text("old")
        link.symlink_to(target)
        return str(link), target
    if kind == "link-chain":
        target.write_text("old")
        (d / f"middle{ext}").symlink_to(target)
        link.symlink_to(d / f"middle{ext}")
        return str(link), target
    if kind == "link-dangling":
        link.symlink_to(target)
        return str(link), target
    if kind == "link-dangling-folder":
        link.symlink_to(d / "nope" / f"t{ext}")
        return str(link), None
    if kind == "link-folder":
        (d / "dir").mkdir()
        link.symlink_to(d / "dir")
        return str(link), None
    if kind == "link-device":
        link.symlink_to(_device(d))
        return str(link), None
    if kind == "link-loop":
        link.symlink_to(d / f"loop2{ext}")
        (d / f"loop2{ext}").symlink_to(link)
        return str(link), None
    raise AssertionError(kind)


def _snapshot(d: Path) -> dict[str, tuple[int, str | None]]:
    """Each entry of ``d`` (recursively): its file type and, for a symlink, where it points."""
    out = {}
    for p in sorted(d.rglob("*")):
        mode = p.lstat().st_mode
        out[str(p.relative_to(d))] = (stat.S_IFMT(mode), os.readlink(p) if p.is_symlink() else None)
    return out


def _json_writer(path: str) -> Any:
    return write_json(path, {"k": [1.0, float("nan")]})


def _atomic_writer(path: str) -> Any:
    with atomic_open(path) as fh:
        fh.write("new\n")


def _cli(option: str) -> Callable[[str], Any]:
    """A writer that is the command line: ``zdpin run ... OPTION path`` (a bad path: exit 2, no run)."""

    def write(path: str) -> None:
        err = io.StringIO()
        with contextlib.redirect_stderr(err), contextlib.redirect_stdout(io.StringIO()):
            code = main(["run", "--duration", "0.02", "--period", "10", "--no-progress", option, path])
        if code == 2:
            raise OutputPathError(err.getvalue())
        assert code == 0, err.getvalue()

    return write


#: Each writer and the file suffix it needs.
WRITERS: dict[str, tuple[Callable[[str], Any], str]] = {
    "write_json": (_json_writer, ".json"),
    "atomic_open": (_atomic_writer, ".out"),
    "cli --json": (_cli("--json"), ".json"),
    "cli --export": (_cli("--export"), ".csv"),
    "cli --save": (_cli("--save"), ".rrd"),
}


@settings(max_examples=200, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(kind=st.sampled_from(KINDS), writer=st.sampled_from(sorted(WRITERS)), check_first=st.booleans())
def test_every_kind_of_output_path(
    tmp_path_factory: pytest.TempPathFactory, kind: str, writer: str, check_first: bool
) -> None:
    """A path either takes a regular file (a symlink's target, replaced; the link kept) or is refused by name.

    Whatever happens, no device, FIFO, folder or symlink is replaced, and no temporary file is left.
    """
    d = tmp_path_factory.mktemp("out")
    write, ext = WRITERS[writer]
    given_path, expected = _make(kind, d, ext)
    before = _snapshot(d)
    try:
        if check_first:
            assert output_target(given_path, "--json") == (expected.resolve() if expected else None)
        write(given_path)
    except OutputPathError as exc:
        assert kind not in GOOD, f"{kind}: refused: {exc}"
        assert (given_path.strip() and given_path in str(exc)) or "empty" in str(exc) or str(d) in str(exc)
        assert _snapshot(d) == before  # nothing created, replaced or removed
        return
    assert kind in GOOD, f"{kind}: {given_path} was written"
    assert expected is not None and stat.S_ISREG(expected.lstat().st_mode)
    assert expected.read_bytes() not in (b"old", b"")
    after = _snapshot(d)
    for name, entry in before.items():  # every entry keeps its type, every symlink points where it did
        assert after[name] == entry, name
    assert not [p for p in after if Path(p).name.startswith(".")], after  # no temporary file left


def test_cli_refuses_a_device_and_keeps_it(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """Item 2: ``--json d/full`` (a character device) is refused, the device stays a device."""
    dev = _device(tmp_path)
    code = main(["run", *SHORT, "--json", str(dev)])
    err = capsys.readouterr().err
    assert code == 2 and "regular files only" in err and str(dev) in err, err
    assert _is_special(dev)


def test_cli_writes_through_a_symlink(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """Item 2: ``--json link.json`` updates the link's target atomically, keeps the link, and says so."""
    (tmp_path / "real").mkdir()
    target = tmp_path / "real" / "r.json"
    target.write_text('{"stale": true}')
    link = tmp_path / "link.json"
    link.symlink_to(target)
    code = main(["run", *SHORT, "--json", str(link)])
    err = capsys.readouterr().err
    assert code == 0, err
    assert link.is_symlink() and os.readlink(link) == str(target)
    record = json.loads(target.read_text())
    assert record["status"] == "ok" and "stale" not in record
    assert "symbolic link" in err and str(target) in err


def test_two_outputs_on_one_file_are_refused(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    target = tmp_path / "r.json"
    (tmp_path / "alias.json").symlink_to(target)
    code = main(["run", *SHORT, "--json", str(target), "--save", str(tmp_path / "alias.json")])
    assert code == 2 and "both name" in capsys.readouterr().err


# -- full disks (item 7) -----------------------------------------------------------------------------------


def test_a_failed_write_names_the_file_and_keeps_the_old_one(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """ENOSPC while writing: one error naming the file, the previous file intact, no temporary left."""
    out = tmp_path / "r.json"
    out.write_text("previous")

    def full(fd: int) -> None:
        raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))

    monkeypatch.setattr("zdpin.io.os.fsync", full)
    with pytest.raises(OutputWriteError, match="No space left on device") as info:
        write_json(out, {"a": 1})
    assert str(out) in str(info.value)
    assert out.read_text() == "previous"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["r.json"]


def test_cli_full_disk_reports_each_output_and_writes_the_others(tmp_path: Path) -> None:
    """Item 7: with files limited to 64 kB (RLIMIT_FSIZE: writes fail as on a full disk), the recording and the
    export fail with one ``zdpin: error`` line each naming the file, and the small JSON is still written."""
    resource = pytest.importorskip("resource")
    js, rrd, csv = tmp_path / "r.json", tmp_path / "r.rrd", tmp_path / "r.csv"
    limit = 64 * 1024

    def small_files() -> None:
        resource.setrlimit(resource.RLIMIT_FSIZE, (limit, limit))

    argv = [sys.executable, "-m", "zdpin", "run", "--duration", "1", "--no-progress"]
    argv += ["--json", str(js), "--save", str(rrd), "--export", str(csv)]
    env = {k: v for k, v in os.environ.items() if k != "RUST_LOG"}
    proc = subprocess.run(argv, capture_output=True, text=True, timeout=120, preexec_fn=small_files, env=env)
    ours = [ln for ln in proc.stderr.splitlines() if ln.startswith("zdpin:")]
    assert not any("re_log_encoding" in ln or "re_sdk" in ln for ln in proc.stderr.splitlines()), proc.stderr
    assert proc.returncode == 1, proc.stderr
    assert "Traceback" not in proc.stderr
    assert any(str(rrd) in ln for ln in ours) and any(str(csv) in ln for ln in ours), ours
    assert all(ln.startswith("zdpin: error: cannot write") for ln in ours), ours
    assert json.loads(js.read_text())["status"] == "ok"
    assert not csv.exists()  # never a truncated CSV under the final name


# -- 0 and 1 samples in every format (item 9) ------------------------------------------------------------


@pytest.fixture(scope="module")
def singular_result(planar5: Robot) -> RunResult:
    """A run that stops before its first sample: planar5 stretched out, ``on_singular="stop"``."""
    q = np.zeros(5)
    path = make_path("circle", planar5.fk(q), 0.5)
    with pytest.raises(SingularityError) as info:
        run(planar5, path, "tdtzd-u", q0=q, options=RunOptions(duration=0.5, on_singular="stop", progress=False))
    result: RunResult = info.value.result  # type: ignore[attr-defined]
    assert result.t.size == 0
    return result


@pytest.fixture(scope="module")
def short_result(planar5: Robot) -> RunResult:
    path = make_path("circle", planar5.fk(planar5.q_reference), 0.004)
    return run(planar5, path, "tdtzd-u", options=RunOptions(tau=1e-3, duration=0.004, progress=False))


def _first(result: RunResult, n: int) -> RunResult:
    """The first n samples of a run (a run stopped after n samples)."""
    cut = {k: v[:n] for k, v in dataclasses.asdict(result).items() if isinstance(v, np.ndarray) and v.ndim >= 1}
    cut["residuals"] = {k: v[:n] for k, v in result.residuals.items()}
    return dataclasses.replace(result, **cut, steps_done=n)


def _read(path: Path) -> dict[str, np.ndarray]:
    if path.suffix == ".npz":
        with np.load(path) as z:
            return {k: z[k] for k in z.files}
    if path.suffix == ".mat":
        from scipy.io import loadmat

        return {k: v for k, v in loadmat(path).items() if not k.startswith("__")}
    lines = path.read_text().splitlines()
    names = lines[0].split(",")
    rows = np.array([[float(x) for x in ln.split(",")] for ln in lines[1:]]).reshape(len(lines) - 1, len(names))
    return {name: rows[:, i] for i, name in enumerate(names)}


@pytest.mark.parametrize("suffix", EXPORT_FORMATS)
@pytest.mark.parametrize("n", [0, 1, 2, 5])
def test_export_any_number_of_samples(
    tmp_path: Path, short_result: RunResult, singular_result: RunResult, suffix: str, n: int
) -> None:
    """Every format holds every column for 0, 1 and more samples, and reads back equal."""
    result = singular_result if n == 0 else _first(short_result, n)
    path = export_timeseries(result, tmp_path / f"x{suffix}")
    back = _read(path)
    cols = timeseries(result)
    if suffix == ".csv":
        for name, v in cols.items():
            flat = v.reshape(v.shape[0], int(np.prod(v.shape[1:], dtype=int)))
            keys = [name] if v.ndim == 1 else [f"{name}_{i}" for i in range(flat.shape[1])]
            for i, key in enumerate(keys):
                assert back[key].shape == (n,)
                np.testing.assert_array_equal(back[key], flat[:, i])
    else:
        assert set(back) == set(cols)
        for name, v in cols.items():
            got = back[name]
            np.testing.assert_array_equal(got.reshape(v.shape) if got.size == v.size else got, v)


def test_cli_export_of_a_run_that_failed_early(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """Item 9 from the CLI: a run diverging within its first steps still writes its CSV, a row per sample."""
    out = tmp_path / "d0.csv"
    code = main(["run", "--solver", "edtzd-u", "--h", "50", *SHORT, "--export", str(out), "--json", str(out) + ".json"])
    capsys.readouterr()
    assert code == 1
    lines = out.read_text().splitlines()
    record = json.loads(Path(str(out) + ".json").read_text())
    assert record["status"] == "diverged" and lines[0].startswith("t,q_joint1,")
    assert len(lines) - 1 == record["steps"] + 1


# -- compare --export (item 16) ----------------------------------------------------------------------------


def test_compare_exports_one_file_per_solver(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "cx.csv"
    code = main(["compare", "--solvers", "pinv,newton", *SHORT, "--export", str(out)])
    capsys.readouterr()
    assert code == 0
    for name in ("pinv", "newton"):
        lines = (tmp_path / f"cx-{name}.csv").read_text().splitlines()
        assert lines[0].startswith("t,") and len(lines) == 1 + 201
    assert not out.exists()


@pytest.mark.parametrize("solvers", [",", "", "pinv,,newton", "pinv,pinv"])
def test_compare_refuses_empty_or_repeated_solvers(solvers: str, capsys: pytest.CaptureFixture[str]) -> None:
    code = main(["compare", "--solvers", solvers, *SHORT])
    err = capsys.readouterr().err
    assert code == 2 and "--solvers" in err and len(err.strip().splitlines()) == 1, err


@pytest.mark.parametrize("option", ["--json", "--save", "--export"])
@pytest.mark.parametrize("value", ["", "  "])
def test_empty_output_names_are_errors(option: str, value: str, capsys: pytest.CaptureFixture[str]) -> None:
    """Item 17: ``--json ""`` was taken as "no JSON"; it is an error naming the option."""
    code = main(["run", *SHORT, option, value])
    err = capsys.readouterr().err
    assert code == 2 and option in err and "empty" in err, err


def test_symlink_notice_is_a_zdpin_warning(tmp_path: Path) -> None:
    (tmp_path / "t.json").write_text("{}")
    (tmp_path / "l.json").symlink_to(tmp_path / "t.json")
    with pytest.warns(ZdpinWarning, match="symbolic link"):
        assert output_target(tmp_path / "l.json", "--json", notice=True) == (tmp_path / "t.json").resolve()


@pytest.mark.parametrize("name", ["results.jsonl", "results.csv", "results.parquet"])
def test_sweep_output_files_are_checked_before_any_point(
    tmp_path: Path, name: str, capsys: pytest.CaptureFixture[str]
) -> None:
    """A sweep folder whose log or table is a device fails at once (the log was appended into it)."""
    dev = _device(tmp_path, name)
    code = main(["sweep", "--param", "solver=pinv", "--param", "duration=0.1", "--out", str(tmp_path), "--no-progress"])
    err = capsys.readouterr().err
    assert code == 2 and "regular files only" in err and name in err, err
    assert _is_special(dev) and sorted(p.name for p in tmp_path.iterdir()) == [name]


def test_paper_files_are_checked_before_running(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    dev = _device(tmp_path, "S2.rrd")
    code = main(["paper", "--save", str(tmp_path), "--no-progress"])
    err = capsys.readouterr().err
    assert code == 2 and "S2.rrd" in err and "regular files only" in err, err
    assert _is_special(dev) and not (tmp_path / "S1.rrd").exists()


def test_compare_export_and_json_on_one_file_are_refused(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    code = main(
        [
            "compare",
            "--solvers",
            "pinv,newton",
            *SHORT,
            "--json",
            str(tmp_path / "c-pinv.csv"),
            "--export",
            str(tmp_path / "c.csv"),
        ]
    )
    assert code == 2 and "both name" in capsys.readouterr().err


def test_an_output_never_overwrites_the_urdf(
    tmp_path: Path, planar5: Robot, capsys: pytest.CaptureFixture[str]
) -> None:
    urdf = tmp_path / "arm.urdf"
    urdf.write_text(planar5.urdf_path.read_text())
    code = main(["run", "--urdf", str(urdf), *SHORT, "--json", str(urdf)])
    assert code == 2 and "--urdf and --json both name" in capsys.readouterr().err
    assert urdf.read_text() == planar5.urdf_path.read_text()
