"""Rerun recording: what a saved ``.rrd`` holds, read back with ``rr.chunk.RrdReader``."""

from __future__ import annotations

import argparse
import math
import os
import sys
import unicodedata
import warnings
import xml.etree.ElementTree as ET
from collections import defaultdict
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pinocchio as pin
import pyarrow as pa
import pytest
import rerun as rr

from zdpin.control import RunOptions, RunResult, Sink, StepBlock, run
from zdpin.diagnostics import Residuals
from zdpin.errors import ConfigError, DivergenceError, StateError, ZdpinWarning
from zdpin.paths import Circle, Square
from zdpin.recording import (
    TIME,
    Recorder,
    close_recording,
    default_blueprint,
    open_recording,
    open_recording_from_args,
    read_scalar_rows,
    read_scalars,
    runs_in,
    show_notebook,
)
from zdpin.recording._columns import properties
from zdpin.recording._columns import scalars as scalar_column
from zdpin.recording._common import series_component
from zdpin.recording._read import _runs_and_views
from zdpin.recording._recorder import FLOAT32_RERUN, _Thinning, rerun_version
from zdpin.recording._urdf import JointSet, _urdf_joints, joint_specs
from zdpin.robot import Robot

PREFIX = "runs/tdtzd-u"
TAU = 1e-3  # of every run here
#: Every series a Recorder logs at every step, each a component of ``P/series``.
SERIES = [
    "error/log10_norm",
    "error/eps",
    "joints/q",
    "joints/qdot",
    "diagnostics/residuals",
    "diagnostics/conditioning",
    "diagnostics/command",
    "joints/limit_margin",
]
#: The 3-D drawings, logged once they have moved a visible amount (1 mm, 1 mrad by default).
DRAWINGS = ["trace", "ee", "target"]
JOINTS = [f"robot/joints/joint{i}" for i in range(1, 6)]  # planar5's


def assert_f32(actual: Any, desired: Any, err_msg: str = "") -> None:
    """Equal within float32 resolution: positions and transforms are stored as float32."""
    np.testing.assert_allclose(actual, desired, rtol=1e-6, atol=1e-6, err_msg=err_msg)


class Rrd:
    """Chunks of a saved recording, grouped by entity: static batches and temporal rows by time.

    Steps are t / τ (the recording has one timeline, ``time``).
    """

    def __init__(self, path: Path, tau: float = TAU) -> None:
        self.tau = tau
        reader = rr.chunk.RrdReader(path)
        self.recordings = reader.recordings()
        self.blueprints = reader.blueprints()
        self.static: dict[str, list[pa.RecordBatch]] = defaultdict(list)
        temporal: dict[str, list[pa.RecordBatch]] = defaultdict(list)
        for chunk in reader.stream():
            batch = chunk.to_record_batch()
            (self.static if chunk.is_static else temporal)[chunk.entity_path].append(batch)
        self.temporal = {e: pa.Table.from_batches(b).sort_by(TIME) for e, b in temporal.items()}

    def entity(self, name: str) -> pa.Table:
        return self.temporal["/" + name]

    def values(self, name: str, column: str) -> np.ndarray:
        return np.array(self.entity(name).column(column).to_pylist(), dtype=float)

    def plot(self, prefix: str, name: str) -> np.ndarray:
        """The values of the plotted series ``name`` of the run ``prefix`` (a component of its ``P/series``)."""
        return self.values(f"{prefix}/series", series_component(name))

    def steps(self, name: str) -> np.ndarray:
        return self._steps(self.entity(name))

    def _steps(self, table: pa.Table) -> np.ndarray:
        ns = np.array(table.column(TIME).cast(pa.int64()).to_pylist(), dtype=float)
        return np.rint(ns / (1e9 * self.tau)).astype(np.int64)

    def static_columns(self, name: str) -> dict[str, Any]:
        out: dict[str, Any] = {}
        for batch in self.static.get("/" + name, []):
            out.update({k: v[-1] for k, v in batch.to_pydict().items()})
        return out

    def texts(self, name: str) -> list[tuple[int, str, str]]:
        t = self.entity(name)
        return [
            (s, lvl[0], txt[0])
            for s, lvl, txt in zip(
                self._steps(t).tolist(),
                t.column("TextLog:level").to_pylist(),
                t.column("TextLog:text").to_pylist(),
                strict=True,
            )
        ]


def _square(robot: Robot) -> Square:
    return Square(robot.fk(np.asarray(robot.q_reference)), 0.5, 2.0)


def _run(
    robot: Robot,
    path: Any,
    sinks: list[Sink],
    duration: float = 0.3,
    block: int = 100,
    **options: Any,
) -> RunResult:
    opts = RunOptions(tau=1e-3, duration=duration, block=block, progress=False, **options)
    return run(robot, path, "tdtzd-u", options=opts, sinks=sinks, h=0.3)


@pytest.fixture(scope="module")
def planar_run(planar5: Robot, tmp_path_factory: pytest.TempPathFactory) -> tuple[RunResult, Rrd]:
    """planar5 along a square, 0.3 s at τ = 1 ms (N = 300: 301 samples) in blocks of 100."""
    path = tmp_path_factory.mktemp("rec") / "planar.rrd"
    result = _run(planar5, _square(planar5), [Recorder.to_file(path)])
    return result, Rrd(path)


@pytest.fixture(scope="module")
def panda_run(panda: Robot, tmp_path_factory: pytest.TempPathFactory) -> tuple[RunResult, Rrd]:
    """The Panda (fingers locked) along a small circle, 0.1 s in blocks of 40."""
    path = tmp_path_factory.mktemp("rec") / "panda.rrd"
    circle = Circle(panda.fk(np.asarray(panda.q_reference)), 0.05, 1.0)
    result = _run(panda, circle, [Recorder.to_file(path)], duration=0.1, block=40)
    return result, Rrd(path)


# -- one run, read back ---------------------------------------------------------------------------


def test_every_series_has_one_row_per_step(planar_run: tuple[RunResult, Rrd]) -> None:
    result, rrd = planar_run
    n = result.steps + 1
    assert n == 301 and result.status == "ok"
    assert len(rrd.recordings) == 1 and rrd.blueprints  # a default blueprint was sent
    np.testing.assert_array_equal(rrd.steps(f"{PREFIX}/series"), np.arange(n))
    ns = np.array(rrd.entity(f"{PREFIX}/series").column(TIME).cast(pa.int64()).to_pylist())
    np.testing.assert_array_equal(ns, np.round(1e9 * result.t).astype(np.int64))
    series = rrd.entity(f"{PREFIX}/series")
    for name in SERIES:  # every plot on every row of the one entity
        assert series.column(series_component(name)).null_count == 0, name
    assert {c for c in series.column_names if c.startswith("zdpin")} == {series_component(s) for s in SERIES}
    # nothing else but the drawings, one entity per moving joint, and the events
    logged = {e.strip("/") for e in rrd.temporal}
    expected = {f"{PREFIX}/{s}" for s in ["series", *DRAWINGS, *JOINTS]} | {f"{PREFIX}/events"}
    assert logged == expected


def test_each_plot_has_its_legend(planar5: Robot, planar_run: tuple[RunResult, Rrd]) -> None:
    """The legends of the plots are static components of ``P/series`` that the blueprint maps onto the lines."""
    _, rrd = planar_run
    style = rrd.static_columns(f"{PREFIX}/series")
    names = {name: style[series_component(name, "names")] for name in SERIES}
    assert names["joints/q"] == planar5.joint_names
    assert names["error/log10_norm"] == ["log10 ‖ε‖ tdtzd-u"]
    assert names["error/eps"] == ["ε_x tdtzd-u", "ε_y tdtzd-u"]
    for name in SERIES:  # a name for each line
        assert len(names[name]) == rrd.plot(PREFIX, name).shape[1], name
    assert len(style[series_component("error/log10_norm", "colors")]) == 1  # the run's colour


def test_values_equal_the_run_result(planar5: Robot, planar_run: tuple[RunResult, Rrd]) -> None:
    result, rrd = planar_run
    P = PREFIX

    def scalars(name: str) -> np.ndarray:
        return rrd.plot(P, name)

    # float64 series are exact; ‖ε‖ is the norm of ε
    np.testing.assert_array_equal(scalars("error/eps"), result.eps)
    np.testing.assert_allclose(np.linalg.norm(scalars("error/eps"), axis=1), result.error_norm, rtol=1e-15)
    np.testing.assert_array_equal(scalars("joints/q"), planar5.joint_angles(result.q))
    np.testing.assert_array_equal(scalars("joints/qdot"), result.qdot)
    names = [r for r in Residuals._fields if r not in ("pinv_error", "penrose2")]  # penrose2 is zd
    np.testing.assert_array_equal(result.residuals["penrose2"], result.residuals["zd"])
    residuals = np.column_stack([result.residuals[r] for r in names])
    np.testing.assert_array_equal(scalars("diagnostics/residuals"), residuals)
    cond = np.column_stack([result.sigma_min, result.manipulability])
    np.testing.assert_array_equal(scalars("diagnostics/conditioning"), cond)
    log10 = np.log10(np.maximum(result.error_norm, 1e-16))
    np.testing.assert_array_equal(scalars("error/log10_norm")[:, 0], log10)
    # positions within float32 tolerance; a planar task is drawn at the tip frame's height
    z = planar5.placement(result.q[0]).translation[2]
    ee = np.column_stack([result.f, np.full(len(result.f), z)])
    target = np.column_stack([result.r_d, np.full(len(result.r_d), z)])
    positions = "Points3D:positions"
    for name, points in (("trace", ee), ("ee", ee), ("target", target)):  # the drawings at the steps they were logged
        assert_f32(rrd.values(f"{P}/{name}", positions)[:, 0], points[rrd.steps(f"{P}/{name}")])
    # the command: velocity scale, damped flag, null-space velocity norm; the joint-limit margins
    command = np.column_stack([result.scale, result.damped.astype(float), np.zeros(result.scale.size)])
    np.testing.assert_array_equal(scalars("diagnostics/command"), command)
    from zdpin.nullspace import limit_margins

    np.testing.assert_array_equal(scalars("joints/limit_margin"), limit_margins(planar5, result.q))


def test_static_path_settings_and_planar_geometry(planar5: Robot, planar_run: tuple[RunResult, Rrd]) -> None:
    result, rrd = planar_run
    strip = np.array(rrd.static_columns(f"{PREFIX}/path")["LineStrips3D:strips"][0])
    path = _square(planar5)
    expected = path.polyline(result.steps * 1e-3, samples=result.steps + 1)
    assert_f32(strip, expected)  # r_d at every t_k, drawn once
    settings = rrd.static_columns(f"{PREFIX}/settings")["TextDocument:text"][0]
    assert '"solver": "tdtzd-u"' in settings and '"tau": 0.001' in settings
    assert "/__properties/runs.tdtzd-u.settings" in rrd.static
    # the planar arm's visuals: a body per link, a marker per joint, a tip
    geometry = [e for e in rrd.static if "/robot/planar5/visual_geometries/" in e]
    for link in ("base_link", "link1", "link3", "link5", "end_effector"):
        assert any(f"/visual_geometries/{link}/" in e for e in geometry), link
    kinds = {c.split(":")[0] for e in geometry for b in rrd.static[e] for c in b.schema.names}
    assert {"Cylinders3D", "Ellipsoids3D"} <= kinds


needs_float32_viewer = pytest.mark.skipif(
    rerun_version() < FLOAT32_RERUN, reason=f"rerun-sdk {rr.__version__}'s viewer draws float32 series wrong"
)


@needs_float32_viewer
def test_float32_series_are_the_float64_ones_rounded(
    planar5: Robot, planar_run: tuple[RunResult, Rrd], tmp_path: Path
) -> None:
    """``precision="float32"``: every plotted series is the float64 recording's, each value rounded to float32."""
    result64, rrd64 = planar_run
    path, path64 = tmp_path / "f32.rrd", tmp_path / "f64.rrd"
    result32 = _run(planar5, _square(planar5), [Recorder.to_file(path, precision="float32")])
    _run(planar5, _square(planar5), [Recorder.to_file(path64)])
    np.testing.assert_array_equal(result32.q, result64.q)  # the run itself is the same
    rrd32 = Rrd(path)
    for name in SERIES:
        column = series_component(name)
        assert rrd64.entity(f"{PREFIX}/series").schema.field(column).type.value_type == pa.float64(), name
        assert rrd32.entity(f"{PREFIX}/series").schema.field(column).type.value_type == pa.float32(), name
        wide, narrow = rrd64.plot(PREFIX, name), rrd32.plot(PREFIX, name)
        np.testing.assert_array_equal(narrow, wide.astype(np.float32).astype(float), err_msg=name)
    # 28 values a step on planar5: 112 B fewer a step before compression
    saved = (path64.stat().st_size - path.stat().st_size) / result32.steps
    assert saved > 60, saved


@pytest.mark.parametrize("precision", ["float16", "double", 32, None])
def test_recorder_precision_names_what_is_allowed(precision: Any) -> None:
    rec = rr.RecordingStream("zdpin-test")
    with pytest.raises(ConfigError, match=rf"precision must be one of float64, float32, got {precision!r}"):
        Recorder(rec, precision=precision)


def test_float32_is_refused_where_the_viewer_draws_it_wrong(monkeypatch: pytest.MonkeyPatch) -> None:
    rec = rr.RecordingStream("zdpin-test")
    for version, refused in (("0.41.0", True), ("0.46.1", True), ("0.47.0", False), ("1.2.0", False)):
        monkeypatch.setattr(rr, "__version__", version)
        if refused:
            with pytest.raises(ConfigError, match=rf"needs rerun-sdk >= 0.47, this is {version}"):
                Recorder(rec, precision="float32")
        else:
            assert Recorder(rec, precision="float32").precision == "float32"


def test_properties_are_the_batches_any_values_makes() -> None:
    values = {"prefix": "runs/a", "tau": 1e-3, "h": float("nan"), "limits": True, "solver": "tdtzd-u"}
    view = {"position": (1.0, -2.0, 0.5), "look_target": (0.0, 0.25, 0.0)}
    for given in (values, view):
        ours = [(b.component_descriptor(), b.as_arrow_array()) for b in properties(given)]
        theirs = [(b.component_descriptor(), b.as_arrow_array()) for b in rr.AnyValues(**given).as_component_batches()]
        assert [d for d, _ in ours] == [d for d, _ in theirs]
        for (_, a), (_, b) in zip(ours, theirs, strict=True):
            assert a.type == b.type and str(a.to_pylist()) == str(b.to_pylist())  # str: nan == nan


def test_a_periodic_path_is_drawn_over_its_first_lap(planar5: Robot, tmp_path: Path) -> None:
    """2.5 laps of a 0.2 s square: the strip is r_d at each t_k of the first lap, which holds every r_d of the run."""
    square = Square(planar5.fk(np.asarray(planar5.q_reference)), 0.05, 0.2)
    result = _run(planar5, square, [Recorder.to_file(tmp_path / "laps.rrd")], duration=0.5)
    strip = np.array(Rrd(tmp_path / "laps.rrd").static_columns(f"{PREFIX}/path")["LineStrips3D:strips"][0])
    assert strip.shape == (201, 3)
    assert_f32(strip, square.polyline(0.2, samples=201))
    z = planar5.placement(result.q[0]).translation[2]
    gaps = np.linalg.norm(strip[None, :, :2] - result.r_d[:, None, :], axis=2).min(axis=1)
    assert gaps.max() < 1e-6 and np.allclose(strip[:, 2], z)  # each step's r_d is a vertex (float32)


def _lag(logged: np.ndarray, values: np.ndarray, euclidean: bool) -> np.ndarray:
    """Per step, how far the drawing (its last logged value at or before the step) is from the run."""
    held = values[logged][np.searchsorted(logged, np.arange(len(values)), side="right") - 1]
    diff = values - held
    return np.linalg.norm(diff, axis=1) if euclidean else np.abs(diff).max(axis=1)


def test_drawings_follow_the_run_within_their_tolerance(planar5: Robot, planar_run: tuple[RunResult, Rrd]) -> None:
    result, rrd = planar_run
    n = result.steps + 1
    z = planar5.placement(result.q[0]).translation[2]
    ee = np.column_stack([result.f, np.full(n, z)])
    target = np.column_stack([result.r_d, np.full(n, z)])
    for name, points, last in (("trace", ee, False), ("ee", ee, True), ("target", target, True)):
        steps = rrd.steps(f"{PREFIX}/{name}")
        assert steps[0] == 0 and (steps[-1] == n - 1 or not last) and 1 < steps.size < n, name
        assert _lag(steps, points, euclidean=True).max() <= 1e-3 + 1e-7, name  # float32 positions
    angles = planar5.joint_angles(result.q)
    steps = rrd.steps(f"{PREFIX}/{JOINTS[0]}")
    assert steps[0] == 0 and steps[-1] == n - 1 and steps.size < n
    assert _lag(steps, angles, euclidean=False).max() <= 1e-3 + 1e-12
    for joint in JOINTS:  # every joint at the same steps
        np.testing.assert_array_equal(rrd.steps(f"{PREFIX}/{joint}"), steps, err_msg=joint)


def _thinned_step_by_step(sends: list[np.ndarray], spacing: float, euclidean: bool, keep_last: bool) -> list[list[int]]:
    """What _Thinning keeps, counted one step at a time.

    A step once the motion reaches a further multiple of ``spacing`` (the motion carried across
    sends), the first step, and with ``keep_last`` the last step of a send.
    """
    kept, prev, along = [], None, 0.0
    for values in sends:
        rows = []
        for i, row in enumerate(np.asarray(values, dtype=float)):
            d = np.zeros_like(row) if prev is None else row - prev
            step = float(np.sqrt(d @ d)) if euclidean else float(np.abs(d).max(initial=0.0))
            before = along
            along += step
            if prev is None or np.floor(along / spacing) > np.floor(before / spacing):
                rows.append(i)
            prev = row
        along -= np.floor(along / spacing) * spacing
        if keep_last:
            if rows[-1:] != [len(values) - 1]:
                rows.append(len(values) - 1)
            along = 0.0
        kept.append(rows)
    return kept


@pytest.mark.parametrize(("euclidean", "keep_last", "width"), [(True, False, 3), (True, True, 3), (False, True, 7)])
def test_thinning_keeps_what_a_step_by_step_count_keeps(euclidean: bool, keep_last: bool, width: int) -> None:
    rng = np.random.default_rng(3)
    walk = np.cumsum(rng.normal(scale=2e-4, size=(2500, width)), axis=0)
    sends = [walk[:900], walk[900:901], walk[901:2500]]
    thin = _Thinning(1e-3, euclidean=euclidean, keep_last=keep_last)
    got = [thin.rows(values).tolist() for values in sends]
    assert got == _thinned_step_by_step(sends, 1e-3, euclidean, keep_last)
    assert 50 < sum(map(len, got)) < 2000  # it thins, and keeps more than the first step


def test_zero_tolerances_log_the_drawings_at_every_step(planar5: Robot, tmp_path: Path) -> None:
    path = tmp_path / "every.rrd"
    recorder = Recorder.to_file(path, trace_spacing=0, robot_tolerance=0)
    result = _run(planar5, _square(planar5), [recorder], duration=0.05)
    rrd = Rrd(path)
    for name in DRAWINGS + JOINTS:
        np.testing.assert_array_equal(rrd.steps(f"{PREFIX}/{name}"), np.arange(result.steps + 1), err_msg=name)
    with pytest.raises(ConfigError, match="trace_spacing"):
        Recorder(open_recording(), trace_spacing=-1.0)
    with pytest.raises(ConfigError, match="robot_tolerance"):
        Recorder(open_recording(), robot_tolerance=math.nan)


def test_each_moving_joint_is_one_entity_with_its_urdf_frames(planar_run: tuple[RunResult, Rrd]) -> None:
    _, rrd = planar_run
    for i, joint in enumerate(JOINTS, start=1):
        table = rrd.entity(f"{PREFIX}/{joint}")
        parent = {c[0] for c in table.column("Transform3D:parent_frame").to_pylist()}
        child = {c[0] for c in table.column("Transform3D:child_frame").to_pylist()}
        assert child == {f"{PREFIX}/link{i}"}  # the viewer reads the frames of each row
        assert parent == {f"{PREFIX}/{'base_link' if i == 1 else f'link{i - 1}'}"}
    # the fixed tip joint is static, the URDF root is attached to the run's own entity frame
    tip = rrd.static_columns(f"{PREFIX}/robot/static/end_effector_joint")
    assert tip["Transform3D:child_frame"] == [f"{PREFIX}/end_effector"]
    root = rrd.static_columns(f"{PREFIX}/robot/root")
    assert root["Transform3D:parent_frame"] == [f"tf#/{PREFIX}"]
    assert root["Transform3D:child_frame"] == [f"{PREFIX}/base_link"]


def test_events_and_end_of_run_are_text_log_entries(planar5: Robot, tmp_path: Path) -> None:
    path = tmp_path / "events.rrd"
    with pytest.warns(ZdpinWarning, match="near singularity"):
        # a threshold above σ_min(J): a near-singularity event at step 0 (reported only)
        result = _run(
            planar5,
            _square(planar5),
            [Recorder.to_file(path)],
            singular_threshold=10.0,
            on_singular="continue",
        )
    assert result.event_count("singular-enter") == 1
    texts = Rrd(path).texts(f"{PREFIX}/events")
    assert texts[0][:2] == (0, "WARN") and texts[0][2].startswith("singular-enter: sigma_min")
    assert texts[-1][:2] == (300, "INFO") and texts[-1][2].startswith("run ok: 301 samples recorded (k = 0 … 300)")


# -- the Panda: meshes, locked joints, joint transforms -------------------------------------------


def test_panda_meshes_resolved_and_collision_left_out(panda_run: tuple[RunResult, Rrd]) -> None:
    _, rrd = panda_run

    def links(component: str) -> set[str]:
        return {
            e.split("/visual_geometries/")[1].split("/")[0]
            for e, batches in rrd.static.items()
            if "/visual_geometries/" in e and any(component in b.schema.names for b in batches)
        }

    expected = {f"panda_link{i}" for i in range(8)} | {"panda_hand", "panda_leftfinger"}
    # every package:// mesh resolved and embedded, the COLLADA files as their triangles (test_meshes.py)
    assert expected <= links("Mesh3D:vertex_positions")
    assert not links("Asset3D:blob")
    assert not any("collision" in e for e in rrd.static)


_FIRST_RECORDING = """
import sys
import numpy as np
from zdpin.control import RunOptions, run
from zdpin.paths import Circle
from zdpin.recording import Recorder
from zdpin.robot import load_robot

panda = load_robot("panda")
circle = Circle(panda.fk(np.asarray(panda.q_reference)), 0.05, 1.0)
run(panda, circle, "tdtzd-u", options=RunOptions(tau=1e-3, duration=0.01, progress=False),
    sinks=[Recorder.to_file(sys.argv[1])], h=0.3)
print(sorted(m for m in sys.modules if m.startswith("pyarrow.compute")))
"""


def test_a_new_process_records_the_panda_without_pyarrow_compute(tmp_path: Path) -> None:
    # ListArray.flatten imports pyarrow.compute: ~55 ms of CPU in a new process's first recording.
    # Two processes: the first reads the URDF (no robot file yet; the session's converted meshes),
    # the second the robot file the first left.
    import subprocess

    from zdpin.recording import mesh_cache_dir

    cache = tmp_path / "cache"
    cache.mkdir()
    mesh_cache_dir().mkdir(parents=True, exist_ok=True)
    (cache / "meshes").symlink_to(mesh_cache_dir(), target_is_directory=True)
    for i in range(2):
        out = subprocess.run(
            [sys.executable, "-c", _FIRST_RECORDING, str(tmp_path / f"first{i}.rrd")],
            capture_output=True,
            text=True,
            timeout=300,
            check=True,
            env={**os.environ, "ZDPIN_CACHE_DIR": str(cache)},
        )
        assert out.stdout.strip().splitlines()[-1] == "[]", out.stdout
        assert (tmp_path / f"first{i}.rrd").stat().st_size > 1_000_000  # the meshes are in it
        assert len(list((cache / "robots").glob("*.chunks"))) == 1  # written by the first, read by the second


def test_panda_joint_transform_equals_pinocchio_placement(panda: Robot, panda_run: tuple[RunResult, Rrd]) -> None:
    result, rrd = panda_run
    P = PREFIX
    joints = [e.strip("/") for e in rrd.temporal if e.startswith(f"/{P}/robot/joints/")]
    assert len(joints) == 7
    model, data = panda.model, panda.model.createData()
    for entity in joints:
        table = rrd.entity(entity)
        steps = rrd.steps(entity)
        assert steps[0] == 0 and steps[-1] == result.steps
        (parent,) = {c[0].removeprefix(f"{P}/") for c in table.column("Transform3D:parent_frame").to_pylist()}
        (child,) = {c[0].removeprefix(f"{P}/") for c in table.column("Transform3D:child_frame").to_pylist()}
        translation = np.array([t[0] for t in table.column("Transform3D:translation").to_pylist()])
        quaternion = np.array([q[0] for q in table.column("Transform3D:quaternion").to_pylist()])
        for i in (0, steps.size // 2, steps.size - 1):
            pin.framesForwardKinematics(model, data, result.q[steps[i]])
            M = data.oMf[model.getFrameId(parent)].inverse() * data.oMf[model.getFrameId(child)]
            R = pin.Quaternion(*quaternion[i][[3, 0, 1, 2]]).normalized().toRotationMatrix()
            assert_f32(translation[i], M.translation, err_msg=child)
            np.testing.assert_allclose(R, M.rotation, atol=2e-6, err_msg=child)


def test_panda_locked_fingers_stay_at_their_value(panda: Robot, panda_run: tuple[RunResult, Rrd]) -> None:
    _, rrd = panda_run
    finger = rrd.static_columns(f"{PREFIX}/robot/static/panda_finger_joint1")
    d = panda.locked["panda_finger_joint1"]
    # the left finger slides along +y of the hand from z = 0.0584
    assert_f32(finger["Transform3D:translation"][0], [0.0, d, 0.0584])
    assert "panda_finger_joint1" not in panda.joint_names


def test_a_robot_read_once_is_sent_again_the_same(planar5: Robot, tmp_path: Path) -> None:
    from zdpin.recording import _urdf, clear_caches

    clear_caches()
    visuals = []
    for i in range(3):  # read, then from the cache, then (caches cleared) read again
        if i == 2:
            clear_caches()
        path = tmp_path / f"again{i}.rrd"
        _run(planar5, _square(planar5), [Recorder.to_file(path)], duration=0.01)
        static = Rrd(path).static
        visuals.append(
            {
                e: [b.drop_columns(["rerun.controls.RowId"]) for b in static[e]]
                for e in static
                if "/visual_geometries/" in e
            }
        )
        assert len(_urdf._LOADED) == 1
    assert visuals[0] and visuals[0] == visuals[1] == visuals[2]


def test_joint_set_matches_rerun_urdf_transforms(panda: Robot, rng: np.random.Generator) -> None:
    tree = rr.urdf.UrdfTree.from_file_path(panda.urdf_path)
    joints = _urdf_joints(joint_specs(tree), "")
    values = rng.uniform(-0.02, 0.02, size=(6, len(joints)))
    t, q = JointSet(joints).transforms(values)
    for i, (j, uj) in enumerate(zip(joints, tree.joints(), strict=True)):
        for k in range(values.shape[0]):
            ref = uj.compute_transform(values[k, i], clamp=False)
            assert ref.translation is not None and ref.quaternion is not None
            ref_t = np.array(ref.translation.as_arrow_array().to_pylist()[0])
            ref_q = np.array(ref.quaternion.as_arrow_array().to_pylist()[0])
            np.testing.assert_allclose(t[k, i], ref_t, atol=1e-6, err_msg=j.name)
            assert abs(abs(float(q[k, i] @ ref_q)) - 1.0) < 1e-6, j.name


# -- failures -------------------------------------------------------------------------------------


class _RaiseAt(Sink):
    """Raises when handed the block that starts at step ``k``."""

    def __init__(self, k: int) -> None:
        self.k = k

    def on_block(self, block: StepBlock) -> None:
        if block.k0 == self.k:
            raise RuntimeError(f"stop at step {self.k}")


@pytest.mark.parametrize("recorder_first", [False, True])
def test_a_failing_sink_leaves_a_readable_rrd(planar5: Robot, tmp_path: Path, recorder_first: bool) -> None:
    """A sink raises on the block starting at k = 150 (blocks of 50 steps).

    The recorder keeps exactly the blocks it was handed before the failure: steps 0 … 149 when
    the raising sink comes first in the list, 0 … 199 when the recorder comes first (it got the
    block k = 150 … 199 before the other sink raised). Either way the file is complete and ends
    with an ERROR entry for the failed run.
    """
    path = tmp_path / "partial.rrd"
    recorder, raiser = Recorder.to_file(path), _RaiseAt(150)
    sinks = [recorder, raiser] if recorder_first else [raiser, recorder]
    with pytest.raises(RuntimeError, match="stop at step 150") as info:
        _run(planar5, _square(planar5), sinks, block=50)
    result: RunResult = info.value.result  # type: ignore[attr-defined]
    assert result.status == "failed"
    k = 200 if recorder_first else 150
    assert recorder.steps_logged == k
    rrd = Rrd(path)
    np.testing.assert_array_equal(rrd.steps(f"{PREFIX}/series"), np.arange(k))
    eps = rrd.plot(PREFIX, "error/eps")
    np.testing.assert_array_equal(eps, result.eps[:k])
    last = rrd.texts(f"{PREFIX}/events")[-1]
    assert last[:2] == (k - 1, "ERROR") and "run failed" in last[2] and "stop at step 150" in last[2]


def test_divergence_is_logged_and_the_steps_before_kept(planar5: Robot, tmp_path: Path) -> None:
    path = tmp_path / "diverged.rrd"
    opts = RunOptions(tau=1e-3, duration=0.3, block=100, progress=False)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ZdpinWarning)  # h outside the stable range, on purpose
        with pytest.raises(DivergenceError) as info:
            run(
                planar5,
                _square(planar5),
                "tdtzd-u",
                options=opts,
                sinks=[Recorder.to_file(path)],
                h=10.0,
            )
    result: RunResult = info.value.result  # type: ignore[attr-defined]
    k = result.steps_done
    assert 0 < k < 100  # diverged inside the first block: the partial block was handed over
    rrd = Rrd(path)
    np.testing.assert_array_equal(rrd.steps(f"{PREFIX}/series"), np.arange(k))
    texts = rrd.texts(f"{PREFIX}/events")
    divergence = [t for t in texts if t[2].startswith("divergence:")]
    assert len(divergence) == 1 and divergence[0][1] == "ERROR"
    assert texts[-1][1] == "ERROR" and texts[-1][2].startswith("run diverged")


# -- several runs, recordings, outputs ------------------------------------------------------------


def test_several_runs_share_one_recording(planar5: Robot, tmp_path: Path) -> None:
    path = tmp_path / "compare.rrd"
    rec = open_recording(save=path)
    results = {}
    for prefix, solver in [("cmp/zd", "tdtzd-u"), ("cmp/pinv", "pinv")]:
        opts = RunOptions(tau=1e-3, duration=0.1, block=40, progress=False)
        kw: dict[str, Any] = {"h": 0.3} if solver == "tdtzd-u" else {}
        results[prefix] = run(planar5, _square(planar5), solver, options=opts, sinks=[Recorder(rec, prefix)], **kw)
    with pytest.raises(ConfigError, match="already used"):
        Recorder(rec, "cmp/zd").on_start(_info(planar5))
    close_recording(rec)
    rrd = Rrd(path)
    assert len(rrd.recordings) == 1
    for prefix, result in results.items():
        eps = rrd.plot(prefix, "error/eps")
        np.testing.assert_array_equal(eps, result.eps)
        frames = {
            c[0]
            for joint in JOINTS
            for c in rrd.entity(f"{prefix}/{joint}").column("Transform3D:child_frame").to_pylist()
        }
        assert frames == {f"{prefix}/link{i}" for i in range(1, 6)}  # each run its own robot
        assert any(e.startswith(f"/{prefix}/robot/planar5/visual_geometries") for e in rrd.static)
    assert runs_in(path) == ["cmp/zd", "cmp/pinv"]
    views = _runs_and_views(path)  # each run's camera, for the notebook's blueprint
    assert all(view is not None and len(view[0]) == 3 for view in views.values())


@pytest.mark.parametrize("rewritable", [True, False])
def test_one_read_of_the_urdf_serves_every_run_each_visual_on_its_runs_frame(
    planar5: Robot, tmp_path: Path, monkeypatch: pytest.MonkeyPatch, rewritable: bool
) -> None:
    """Runs of one arm under several prefixes: Rerun reads the URDF once, without a frame prefix.

    Each run's visuals name its own frames. Where Rerun's frame names cannot be rewritten (emulated:
    no chunk is a frame alone), it reads the URDF again under each run's prefix.
    """
    from zdpin.recording import _urdf, clear_caches

    clear_caches()
    monkeypatch.setenv("ZDPIN_CACHE_DIR", str(tmp_path / "cache"))  # no robot file from another test
    if not rewritable:
        monkeypatch.setattr(_urdf, "_frame_only", lambda batch: None)
    reads: list[str | None] = []
    loader = rr.urdf.UrdfTree.from_file_path

    def counting(path: Any, *args: Any, **kwargs: Any) -> Any:
        reads.append(kwargs.get("frame_prefix"))
        return loader(path, *args, **kwargs)

    monkeypatch.setattr(rr.urdf.UrdfTree, "from_file_path", staticmethod(counting))
    path = tmp_path / "frames.rrd"
    rec = open_recording(save=path)
    prefixes = ["a/one", "b/two", "c"]
    try:
        for prefix in prefixes:
            _run(planar5, _square(planar5), [Recorder(rec, prefix)], duration=0.01)
        close_recording(rec)
    finally:
        clear_caches()  # no emulated reads left for other tests
    assert reads == ([None] if rewritable else [None, "a/one/", "b/two/", "c/"])
    rrd = Rrd(path)
    placed = {}
    for prefix in prefixes:
        root = f"/{prefix}/robot/planar5"
        frames = {
            e[len(root) :]: rrd.static_columns(e[1:])["CoordinateFrame:frame"]
            for e in rrd.static
            if e.startswith(root) and "CoordinateFrame:frame" in rrd.static_columns(e[1:])
        }
        assert frames and all(f[0].startswith(f"{prefix}/") for f in frames.values())
        placed[prefix] = {e: f[0][len(prefix) + 1 :] for e, f in frames.items()}
    assert placed["a/one"] == placed["b/two"] == placed["c"]  # the same links, each under its run
    assert planar5.urdf is not None
    links = ET.fromstring(planar5.urdf.text).iter("link")
    drawn = {link.get("name") for link in links if link.find("visual") is not None}
    assert set(placed["c"].values()) == drawn | {"base_link"}  # and the root, on Pinocchio's world


def _info(robot: Robot) -> Any:
    """The RunInfo a run hands its sinks, taken from a 1-step run."""

    class Grab(Sink):
        def on_start(self, info: Any) -> None:
            self.info = info

    grab = Grab()
    run(
        robot,
        _square(robot),
        "pinv",
        options=RunOptions(tau=1e-3, duration=1e-3, progress=False),
        sinks=[grab],
    )
    return grab.info


def test_each_recorder_file_gets_its_own_recording_id(planar5: Robot, tmp_path: Path) -> None:
    ids = []
    for i in range(2):
        path = tmp_path / f"run{i}.rrd"
        _run(planar5, _square(planar5), [Recorder.to_file(path)], duration=0.01)
        ids.append(Rrd(path).recordings[0].recording_id)
    assert ids[0] != ids[1]


def test_a_recorder_records_one_run(planar5: Robot) -> None:
    recorder = Recorder(open_recording())  # no output: buffered in memory
    recorder.on_start(_info(planar5))
    with pytest.raises(StateError, match="one run"):
        recorder.on_start(_info(planar5))
    with pytest.raises(ConfigError, match="entity prefix"):
        Recorder(open_recording(), "runs/bad name")
    with pytest.raises(ConfigError, match="RecordingStream"):
        Recorder("file.rrd")  # type: ignore[arg-type]


def test_blocks_are_gathered_and_sent_in_few_calls(planar5: Robot, tmp_path: Path) -> None:
    sent: list[int] = []

    class Watch(Sink):  # runs after the recorder: sees how many steps it has sent so far
        def on_block(self, block: StepBlock) -> None:
            sent.append(recorder.steps_logged)

    recorder = Recorder.to_file(tmp_path / "gather.rrd", flush_steps=120, flush_seconds=1e3)
    result = _run(planar5, _square(planar5), [recorder, Watch()], block=50)
    # blocks of 50: sent once 120 steps have gathered (after 150, 300), the last step at the end
    assert sent == [0, 0, 150, 150, 150, 300, 300]
    assert recorder.steps_logged == result.steps + 1 == 301
    with pytest.raises(ConfigError, match="flush_steps"):
        Recorder(open_recording(), flush_steps=0)


def test_open_recording_from_the_standard_cli_flags(planar5: Robot, tmp_path: Path) -> None:
    parser = argparse.ArgumentParser()
    rr.script_add_args(parser)
    args = parser.parse_args(["--save", str(tmp_path / "cli.rrd")])
    rec = open_recording_from_args(args)
    _run(planar5, _square(planar5), [Recorder(rec, close=True)], duration=0.01)
    assert Rrd(tmp_path / "cli.rrd").steps(f"{PREFIX}/series").tolist() == list(range(11))


def test_default_blueprint_needs_a_run() -> None:
    assert isinstance(default_blueprint(["a/b", "c"]), rr.blueprint.Blueprint)
    with pytest.raises(ConfigError, match="at least one"):
        default_blueprint([])


def _blueprint_items(container: object) -> Iterator[object]:
    """The views and containers under a blueprint container, depth first."""
    for item in getattr(container, "contents", None) or []:
        if not isinstance(item, str):  # a view's contents are entity paths
            yield item
            yield from _blueprint_items(item)


def test_default_blueprint_names_read_as_written() -> None:
    # the viewer's font drops combining marks: "q̇" was drawn as "q", two tabs "q · run"
    items = _blueprint_items(default_blueprint(["runs/a", "runs/b"]).root_container)
    names = [item.name for item in items if getattr(item, "name", None)]  # type: ignore[attr-defined]
    assert "q · a" in names and "dq/dt · a" in names
    assert len(names) == len(set(names)), names
    marked = [name for name in names if any(unicodedata.combining(c) for c in name)]
    assert not marked, marked


def _eyes(blueprint: rr.blueprint.Blueprint) -> list[np.ndarray]:
    """The eye position of every 3-D view of a blueprint, in order."""
    views = [v for v in _blueprint_items(blueprint.root_container) if isinstance(v, rr.blueprint.Spatial3DView)]
    return [np.asarray(v.properties["EyeControls3D"].position.as_arrow_array().to_pylist()[0]) for v in views]


def test_side_by_side_views_look_from_farther() -> None:
    # a view one of two or three in a row is narrower: its eye backs off so that the arm still fits
    eye, target = np.array([1.0, 2.0, 3.0]), np.array([0.0, 0.0, 1.0])
    views = {f"runs/{i}": (tuple(eye), tuple(target)) for i in range(4)}
    for n, farther in ((1, 1.0), (2, 1.35), (3, 1.35**2), (4, 1.0)):  # four make a 2 × 2 grid
        eyes = _eyes(default_blueprint([f"runs/{i}" for i in range(n)], views=views))
        assert len(eyes) == n
        for found in eyes:
            np.testing.assert_allclose(found, target + farther * (eye - target), rtol=1e-6)  # float32


# -- notebooks ------------------------------------------------------------------------------------


@pytest.fixture
def notebook_viewer(monkeypatch: pytest.MonkeyPatch) -> Iterator[list[bytes]]:
    """Rerun's notebook widget, imported with a dummy asset URL (inlining it takes ~20 s).

    The data it is sent is captured instead of delivered to a browser.
    """
    pytest.importorskip("rerun_notebook")
    if "rerun_notebook" not in sys.modules:
        monkeypatch.setenv("RERUN_NOTEBOOK_ASSET", "http://127.0.0.1:9/widget.js")
    import rerun_notebook

    sent: list[bytes] = []
    monkeypatch.setattr(rerun_notebook.Viewer, "send_rrd", lambda self, data: sent.append(data))
    yield sent


def test_show_notebook_replays_a_saved_run(
    planar5: Robot,
    notebook_viewer: list[bytes],
    tmp_path: Path,
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    path = tmp_path / "nb.rrd"
    _run(planar5, _square(planar5), [Recorder.to_file(path)], duration=0.05)
    monkeypatch.delenv("RERUN_NOTEBOOK_ASSET", raising=False)
    viewer = show_notebook(path, width=800, height=500, display=False)
    plotted: set[str] = set()
    assert list(_runs_and_views(path, plotted)) == [PREFIX] and plotted == {PREFIX}  # shown with our blueprint
    assert os.environ["RERUN_NOTEBOOK_ASSET"] == "inline"  # offline unless told otherwise
    assert type(viewer).__name__ == "Viewer"
    assert sum(len(b) for b in notebook_viewer) > 0.5 * path.stat().st_size
    with pytest.raises(ConfigError, match="no recording file"):
        show_notebook(tmp_path / "missing.rrd", display=False)


def test_read_scalars_gives_a_series_by_step(planar5: Robot, tmp_path: Path) -> None:
    path = tmp_path / "read.rrd"
    result = _run(planar5, _square(planar5), [Recorder.to_file(path, "run")], block=64)
    steps, values = read_scalars(path, "run/error/eps")
    np.testing.assert_array_equal(steps, np.arange(301))
    np.testing.assert_array_equal(values, result.eps)
    assert read_scalar_rows(path, "/run/joints/q") == 301
    assert read_scalar_rows(path, "run/nothing") == 0


def test_read_scalars_reads_a_file_with_an_entity_per_plot(
    planar5: Robot, tmp_path: Path, monkeypatch: pytest.MonkeyPatch, notebook_viewer: list[bytes]
) -> None:
    """Files of earlier zdpin versions gave each plot an entity of its own (``P/error/eps``, Scalars)."""
    path = tmp_path / "old.rrd"
    recorder = Recorder.to_file(path, "run")
    send = recorder.recording.send_columns

    def per_plot(entity: str, indexes: Any, columns: Any) -> None:
        if not entity.endswith("/series"):
            return send(entity, indexes=indexes, columns=columns)
        steps = len(indexes[0].as_arrow_array())
        names = {series_component(name): name for name in SERIES}
        for column in columns:
            name = names[column.component_descriptor().component]
            values = np.asarray(column.as_arrow_array().flatten()).reshape(steps, -1)  # type: ignore[attr-defined]
            send(entity[: -len("series")] + name, indexes=indexes, columns=[scalar_column(values)])
        return None

    log = recorder.recording.log

    def no_series(entity: str, *args: Any, **kwargs: Any) -> None:  # the legends were on each plot's entity
        if not entity.endswith("/series"):
            log(entity, *args, **kwargs)

    monkeypatch.setattr(recorder.recording, "send_columns", per_plot)
    monkeypatch.setattr(recorder.recording, "log", no_series)
    result = _run(planar5, _square(planar5), [recorder])
    rrd = Rrd(path)
    assert "/run/series" not in rrd.temporal and "/run/error/eps" in rrd.temporal  # the old layout
    plotted: set[str] = set()
    assert list(_runs_and_views(path, plotted)) == ["run"] and not plotted  # shown without our blueprint
    show_notebook(path, display=False)
    assert sum(len(b) for b in notebook_viewer) > 0.5 * path.stat().st_size
    steps, values = read_scalars(path, "run/error/eps")
    np.testing.assert_array_equal(steps, np.arange(301))
    np.testing.assert_array_equal(values, result.eps)
    np.testing.assert_array_equal(read_scalars(path, "run/joints/q")[1], planar5.joint_angles(result.q))


def test_read_scalars_needs_the_run_that_holds_the_series(tmp_path: Path) -> None:
    path = tmp_path / "foreign.rrd"  # a series no zdpin run recorded: no tau to count its steps with
    rec = open_recording(save=path)
    rec.send_columns(
        "other/series",
        indexes=[rr.TimeColumn(TIME, duration=np.array([0.0, 0.5]))],
        columns=rr.Scalars.columns(scalars=[1.0, 2.0]),
    )
    close_recording(rec)
    with pytest.raises(ConfigError, match="'other/series' belongs to none of the runs"):
        read_scalars(path, "other/series")


def test_log10_floor_keeps_the_plot_finite(planar_run: tuple[RunResult, Rrd]) -> None:
    result, rrd = planar_run
    log10 = rrd.plot(PREFIX, "error/log10_norm")[:, 0]
    assert np.all(np.isfinite(log10)) and log10.min() >= -16.0
    assert math.isclose(log10[-1], math.log10(result.error_norm[-1]))


def test_serve_binds_loopback_by_default_and_warns_otherwise(monkeypatch: pytest.MonkeyPatch) -> None:
    import zdpin.recording._streams as streams  # where _start_web_viewer looks up subprocess, socket

    started: list[list[str]] = []

    class FakeProc:
        def poll(self) -> None:
            return None

        def kill(self) -> None:
            pass

    def fake_popen(cmd: list[str], **kwargs: object) -> FakeProc:
        started.append(cmd)
        return FakeProc()

    class FakeConn:
        def __enter__(self) -> FakeConn:
            return self

        def __exit__(self, *a: object) -> None:
            pass

    monkeypatch.setattr(streams.subprocess, "Popen", fake_popen)
    monkeypatch.setattr(streams.socket, "create_connection", lambda *a, **k: FakeConn())
    with warnings.catch_warnings():
        warnings.simplefilter("error", ZdpinWarning)  # loopback: no warning
        streams._start_web_viewer("id-1", "127.0.0.1", 9090)
    assert started[-1][started[-1].index("--bind") + 1] == "127.0.0.1"
    with pytest.warns(ZdpinWarning, match="listen on 0.0.0.0: anyone who can reach this machine"):
        streams._start_web_viewer("id-2", "0.0.0.0", 9090)
    assert started[-1][started[-1].index("--bind") + 1] == "0.0.0.0"
    assert main_bind_default() == "127.0.0.1"


def main_bind_default() -> str:
    from zdpin.cli import build_parser

    return str(build_parser().parse_args(["run"]).bind)


def test_a_new_signal_is_one_declaration(planar3: Robot, tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """One entry in SERIES reaches the blocks, the result, its export columns and the recording.

    Here the guard's σ_min of each tick (a Command field), with no other edit.
    """
    from zdpin.control import records
    from zdpin.recording import Recorder, read_scalar_rows

    monkeypatch.setattr(records, "SERIES", (*records.SERIES, records.Series("guard_sigma", "", "sigma_min")))
    seen: list[int] = []

    class Probe(Sink):
        def on_block(self, block: StepBlock) -> None:
            seen.append(len(block.guard_sigma))  # type: ignore[attr-defined]

    rec = Recorder.to_file(tmp_path / "r.rrd", prefix="run")
    path = Circle(planar3.fk(planar3.q_reference), 0.1, 1.0)
    res = run(planar3, path, "pinv", options=RunOptions(duration=0.5, block=100, progress=False), sinks=[rec, Probe()])
    assert sum(seen) == res.steps_done == 501
    assert res.guard_sigma.shape == (501,)  # type: ignore[attr-defined]
    assert res.columns()["guard_sigma"].shape == (501,)
    assert read_scalar_rows(tmp_path / "r.rrd", "run/signals/guard_sigma") == 501
