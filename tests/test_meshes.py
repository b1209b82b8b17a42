"""COLLADA visuals recorded as triangles (zdpin.recording.collada_triangles), and the mesh cache."""

from __future__ import annotations

import json
import re
import shutil
import warnings
from pathlib import Path

import numpy as np
import pytest

from zdpin.errors import ZdpinWarning
from zdpin.recording import Triangles, collada_triangles, mesh_cache_dir
from zdpin.robot import Robot

QUAD = Path(__file__).parent / "data" / "meshes" / "quad.dae"
TEXTURE = '<library_images><image id="i"><init_from>t.png</init_from></image></library_images>'


@pytest.fixture(autouse=True)
def cache(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Path:
    """A mesh cache of this test's own."""
    monkeypatch.setenv("ZDPIN_CACHE_DIR", str(tmp_path / "cache"))
    return tmp_path / "cache" / "meshes"


def _variant(tmp_path: Path, old: str, new: str) -> Path:
    text = QUAD.read_text()
    assert old in text
    out = tmp_path / "variant.dae"
    out.write_text(text.replace(old, new))
    return out


def test_a_quad_becomes_its_two_triangles_moved_by_its_node(cache: Path) -> None:
    tri = collada_triangles(QUAD)
    assert tri is not None
    # the node's matrix moves the unit square by (0.5, 0, 2)
    corners = {tuple(p) for p in tri.positions.tolist()}
    assert corners == {(0.5, 0.0, 2.0), (1.5, 0.0, 2.0), (1.5, 1.0, 2.0), (0.5, 1.0, 2.0)}
    assert tri.indices.shape == (2, 3) and set(tri.indices.ravel().tolist()) == {0, 1, 2, 3}
    np.testing.assert_allclose(tri.normals, np.tile([0.0, 0.0, 1.0], (4, 1)))
    # diffuse 0.25 (linear, as COLLADA gives it) is sRGB 137; drawn opaque
    assert tri.colors.tolist() == [[137, 137, 137, 255]] * 4
    assert list(cache.glob("*.tri")), "the triangles are kept on disk"


@pytest.mark.parametrize(
    ("old", "new", "why"),
    [
        ("<up_axis>Z_UP</up_axis>", "<up_axis>Y_UP</up_axis>", "another up axis"),
        ("<up_axis>Z_UP</up_axis>", "", "no up axis: COLLADA's default is Y_UP"),
        ('meter="1"', 'meter="0.001"', "another unit"),
        ("<library_effects>", f"{TEXTURE}<library_effects>", "a texture"),
        ("<p>0 0 1 0 2 0 0 0 2 0 3 0</p>", "<p>0 0 1 0 2", "a broken document"),
    ],
)
def test_a_file_that_would_not_draw_the_same_is_kept_as_it_is(tmp_path: Path, old: str, new: str, why: str) -> None:
    assert collada_triangles(_variant(tmp_path, old, new)) is None, why


def test_the_cache_is_read_instead_of_the_file(tmp_path: Path, cache: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    import trimesh

    source = tmp_path / "quad.dae"
    shutil.copy(QUAD, source)
    first = collada_triangles(source)
    assert first is not None

    def no_reading(*args: object, **kwargs: object) -> None:
        raise AssertionError("the COLLADA file was read again")

    monkeypatch.setattr(trimesh, "load", no_reading)
    again = collada_triangles(source)
    assert again is not None
    for name in ("positions", "normals", "indices", "colors"):
        np.testing.assert_array_equal(getattr(again, name), getattr(first, name))


def test_a_changed_file_or_a_damaged_cache_entry_is_converted_again(tmp_path: Path, cache: Path) -> None:
    source = tmp_path / "quad.dae"
    shutil.copy(QUAD, source)
    assert collada_triangles(source) is not None
    (entry,) = cache.glob("*.tri")
    whole = entry.read_bytes()
    first_index = 24 + 4 * 24  # the header, then the quad's 4 positions and 4 normals (float32 × 3 each)
    bad_index = whole[:first_index] + b"\xff" * 4 + whole[first_index + 4 :]  # a vertex that does not exist
    for damaged in (b"not a tri file", whole[: len(whole) // 2], whole[:-30], whole + b"x", bad_index):
        entry.write_bytes(damaged)
        tri = collada_triangles(source)
        assert tri is not None and tri.indices.shape == (2, 3)
        assert entry.read_bytes() == whole  # written again
    source.write_text(QUAD.read_text().replace("1 1 0 0 1 0", "2 2 0 0 2 0"))  # a new file: new size
    moved = collada_triangles(source)
    assert moved is not None and float(moved.positions[:, 1].max()) == 2.0


def test_without_a_writable_cache_it_converts_every_time_and_says_so_once(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    blocker = tmp_path / "a-file"
    blocker.write_text("")
    monkeypatch.setenv("ZDPIN_CACHE_DIR", str(blocker))  # its "meshes" folder cannot be made
    assert mesh_cache_dir() == blocker / "meshes"
    with pytest.warns(ZdpinWarning, match=r"mesh cache .*a-file.*meshes cannot be written.*ZDPIN_CACHE_DIR"):
        assert collada_triangles(QUAD) is not None
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # the second conversion converts again, silently
        assert collada_triangles(QUAD) is not None


def _collada_triangle_count(path: Path) -> int:
    text = path.read_text(encoding="utf-8")
    return sum(int(n) for n in re.findall(r"<triangles\b[^>]*\bcount=\"(\d+)\"", text))


def _area(tri: Triangles) -> float:
    p = tri.positions.astype(float)[tri.indices]
    return float(0.5 * np.linalg.norm(np.cross(p[:, 1] - p[:, 0], p[:, 2] - p[:, 0]), axis=1).sum())


def test_the_pandas_meshes_keep_every_triangle_and_their_area(panda: Robot) -> None:
    import trimesh

    files = sorted({f for f in (panda.resolve_uri(v) for v in _visual_uris(panda)) if f is not None})
    assert len(files) >= 9 and all(f.suffix == ".dae" for f in files)
    kept = 0
    for f in files:
        tri = collada_triangles(f)
        assert tri is not None, f
        assert tri.indices.shape[0] == _collada_triangle_count(f), f  # counted in the document itself
        raw = trimesh.load(f, force="scene", process=False).to_geometry()  # the file's own vertices, unwelded
        assert _area(tri) == pytest.approx(float(raw.area), rel=1e-5), f
        lo, hi = raw.bounds
        np.testing.assert_allclose(tri.positions.min(axis=0), lo, atol=1e-6)
        np.testing.assert_allclose(tri.positions.max(axis=0), hi, atol=1e-6)
        # unit normals wherever a triangle has an area (the files have a few degenerate ones)
        p = tri.positions.astype(float)[tri.indices]
        drawn = np.unique(tri.indices[np.linalg.norm(np.cross(p[:, 1] - p[:, 0], p[:, 2] - p[:, 0]), axis=1) > 1e-12])
        np.testing.assert_allclose(np.linalg.norm(tri.normals[drawn], axis=1), 1.0, atol=1e-5)
        assert (tri.colors[:, 3] == 255).all()
        kept += tri.nbytes
    assert kept < 0.5 * sum(f.stat().st_size for f in files)  # what the conversion is for


def _visual_uris(robot: Robot) -> list[str]:
    import xml.etree.ElementTree as ET

    assert robot.urdf is not None
    root = ET.fromstring(robot.urdf.text)
    return [m.get("filename", "") for v in root.iter("visual") for m in v.iter("mesh")]


def test_first_conversions_show_progress_once(panda: Robot, monkeypatch: pytest.MonkeyPatch) -> None:
    import rerun as rr

    from zdpin.recording import _urdf

    bars: list[int] = []

    class Bar:
        def __init__(self, total: int, progress: bool | None) -> None:
            bars.append(total)
            self.done = 0

        def update(self, n: int) -> None:
            self.done += n

        def close(self) -> None:
            assert self.done == bars[-1]  # one step per file converted

    monkeypatch.setattr(_urdf, "_conversion_bar", Bar)
    _urdf.clear_caches()
    _urdf.log_robot(rr.RecordingStream("zdpin-test"), panda, "first", progress=True)
    _urdf.clear_caches()
    _urdf.log_robot(rr.RecordingStream("zdpin-test"), panda, "again", progress=True)  # all cached: no bar
    assert bars == [10]  # the Panda's ten COLLADA files (both fingers share one)


def _arm(folder: Path) -> Path:
    """Two links showing the quad, one scaled and raised (the URDF's own <mesh scale> and <origin>)."""
    shutil.copy(QUAD, folder / "quad.dae")
    joint = '<joint name="j1" type="revolute"><parent link="base_link"/><child link="link1"/><origin xyz="0 0 0.5"/>'
    urdf = folder / "arm.urdf"
    urdf.write_text(
        '<robot name="arm">'
        '<link name="base_link"><visual><origin xyz="0 0 0.1"/><geometry><mesh filename="quad.dae" scale="2 2 2"/>'
        "</geometry></visual></link>"
        '<link name="link1"><visual><geometry><mesh filename="quad.dae"/></geometry></visual></link>'
        '<link name="tool0"/>'
        f'{joint}<axis xyz="0 0 1"/><limit lower="-3" upper="3" effort="1" velocity="5"/></joint>'
        '<joint name="tool" type="fixed"><parent link="link1"/><child link="tool0"/><origin xyz="0.5 0 0"/></joint>'
        "</robot>"
    )
    return urdf


def test_a_converted_visual_keeps_its_link_origin_and_scale(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    from zdpin.recording import _urdf
    from zdpin.robot import load_robot

    robot = load_robot(_arm(tmp_path), frame="tool0")

    def chunks() -> tuple[dict[str, list[str]], set[str]]:
        _urdf.clear_caches()
        loaded = _urdf._load(robot, "run/")
        placed: dict[str, list[str]] = {}
        for c in loaded.visuals:
            batch = c.to_record_batch()
            for name in batch.schema.names:
                if "RowId" not in name:
                    placed.setdefault(c.entity_path, []).append(f"{name}={batch.column(name).to_pylist()}")
        return {e: sorted(v) for e, v in placed.items()}, {e for e, _ in loaded.meshes}

    converted, meshes = chunks()
    monkeypatch.setattr(_urdf, "collada_triangles", lambda path: None)
    monkeypatch.setattr(_urdf, "_from_file", lambda *args: None)  # the robot cache holds the converted reading
    kept, none = chunks()
    assert meshes == {"/arm/visual_geometries/base_link/visual_0", "/arm/visual_geometries/link1/visual_0"}
    assert not none
    blobs = {e: [v for v in vs if v.startswith("Asset3D")] for e, vs in kept.items()}
    assert {e for e, v in blobs.items() if v} == meshes  # the files, where the triangles are otherwise
    # everything else Rerun wrote for the visuals (frames, origins, the scale 2) is the same
    assert converted == {e: [v for v in vs if not v.startswith("Asset3D")] for e, vs in kept.items()}
    assert any("InstancePoses3D:scales=[[[2.0, 2.0, 2.0]]]" in v for v in converted[min(meshes)])
    _urdf.clear_caches()


def test_the_robot_cache_serves_a_later_process_and_a_damaged_or_stale_file_is_read_again(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """What a reading of the URDF gives is kept, in ``robots/<hash>.chunks`` beside the meshes.

    The next process (emulated by clearing the in-memory caches) sends the same chunks, root link and
    joints without Rerun's loader streaming the visuals again; a file shorter than its record, a
    record that lacks what it should hold, or a mesh file changed since, is read again.
    """
    import os

    import rerun as rr

    from zdpin.recording import _urdf
    from zdpin.robot import load_robot

    monkeypatch.setenv("ZDPIN_CACHE_DIR", str(tmp_path / "cache"))
    robot = load_robot(_arm(tmp_path), frame="tool0")
    streams: list[int] = []
    stream = rr.urdf.UrdfTree.stream

    def counting(self: object, *args: object, **kwargs: object) -> object:
        streams.append(1)
        return stream(self, *args, **kwargs)  # type: ignore[arg-type]

    monkeypatch.setattr(rr.urdf.UrdfTree, "stream", counting)

    def placed() -> dict[str, object]:
        _urdf.clear_caches()  # what a new process knows
        loaded = _urdf._load(robot, "run/")
        out: dict[str, object] = {"frames": sorted(loaded.frames), "root": loaded.root, "joints": loaded.joints}
        for c in [*loaded.visuals, *(c for _, c in loaded.meshes)]:
            batch = c.to_record_batch()
            cols = {n: batch.column(n).to_pylist() for n in batch.schema.names if "RowId" not in n}
            out.setdefault(c.entity_path, []).append(cols)  # type: ignore[union-attr]
        return out

    first = placed()  # read from the URDF, kept in the robot cache
    files = list((tmp_path / "cache" / "robots").glob("*.chunks"))
    assert len(files) == 1 and files[0].with_suffix(".json").is_file() and len(streams) == 1
    assert any(e.endswith("link1/visual_0") for e in first) and first["frames"]
    assert first["root"] == "base_link" and [j["name"] for j in first["joints"]] == ["j1", "tool"]
    assert placed() == first and len(streams) == 1  # from the file
    os.utime(files[0], ns=(0, 0))
    assert placed() == first and files[0].stat().st_mtime_ns > 0  # marked as used: pruned last
    damaged = files[0].with_name("damaged")
    damaged.write_bytes(files[0].read_bytes()[:-64])
    os.replace(damaged, files[0])  # a cached file is only ever replaced, never written in place
    assert placed() == first and len(streams) == 2  # read again, and kept whole again
    assert placed() == first and len(streams) == 2
    record = files[0].with_suffix(".json")
    kept = json.loads(record.read_text())
    record.write_text(json.dumps({**kept, "joints": [{"name": "joint1"}]}))  # a record without a joint's fields
    assert placed() == first and len(streams) == 3
    record.write_text(json.dumps({**kept, "segments": kept["segments"][:-1]}))  # a chunk left out
    assert placed() == first and len(streams) == 4
    mesh = tmp_path / "quad.dae"
    os.utime(mesh, ns=(mesh.stat().st_atime_ns, mesh.stat().st_mtime_ns + 10**9))  # changed since
    assert placed() == first and len(streams) == 5
    # a COLLADA file that did not convert may in a later process: that arm is not kept
    monkeypatch.setenv("ZDPIN_CACHE_DIR", str(tmp_path / "other"))
    monkeypatch.setattr(_urdf, "collada_triangles", lambda path: None)
    placed()
    assert not list((tmp_path / "other").glob("robots/*"))
    _urdf.clear_caches()


def test_the_robot_cache_keeps_the_most_recently_used_files(tmp_path: Path) -> None:
    """The oldest robot files beyond ROBOT_FILES go, with their records; a writer's temporary file stays.

    A URDF edited again and again makes a robot file each time. Files of the former format (``.rrd``)
    all go.
    """
    import os

    from zdpin.recording import _urdf
    from zdpin.recording._cachefiles import CHUNKS, prune

    n = _urdf.ROBOT_FILES + 4
    for i in range(n):
        for suffix in (CHUNKS, ".json"):
            f = tmp_path / f"robot{i:02d}{suffix}"
            f.write_text("x")
            os.utime(f, ns=(i * 10**9, i * 10**9))
    for suffix in (".rrd", ".json"):
        (tmp_path / f"former{suffix}").write_text("x")
    (tmp_path / f".robot00.123.tmp{CHUNKS}").write_text("being written")
    prune(tmp_path, CHUNKS, _urdf.ROBOT_FILES, former=".rrd")  # as _write_robot_file calls it
    left = sorted(f.name for f in tmp_path.glob(f"robot*{CHUNKS}"))
    assert left == [f"robot{i:02d}{CHUNKS}" for i in range(4, n)]
    assert sorted(f.stem for f in tmp_path.glob("robot*.json")) == [f.removesuffix(CHUNKS) for f in left]
    assert not list(tmp_path.glob("former*"))
    assert (tmp_path / f".robot00.123.tmp{CHUNKS}").exists()
