"""The default blueprint kept as chunks (:mod:`zdpin.recording._layouts`).

The same blueprint as Rerun's own ``send_blueprint`` writes, built once per layout, kept on disk,
built again when damaged.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import pyarrow as pa
import pytest
import rerun as rr

import zdpin.recording._layouts as layouts
import zdpin.recording._streams as streams
from zdpin.recording import close_recording, open_recording

RUNS: dict[str, Any] = {"runs/a": ((1.0, 1.0, 1.0), (0.0, 0.0, 0.0)), "runs/b": None}


@pytest.fixture(autouse=True)
def _own_cache(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("ZDPIN_CACHE_DIR", str(tmp_path / "cache"))
    layouts.forget_layouts()


def blueprint_content(rrd: Path) -> list[tuple[str, str]]:
    """Every blueprint chunk of a file as (entity, its columns' values), sorted; log times left out."""
    reader = rr.chunk.RrdReader(rrd)
    (store,) = reader.blueprints()
    out = []
    for chunk in reader.stream(store=store):
        batch = chunk.to_record_batch()
        values = {
            name: batch.column(name).to_pylist()
            for name in batch.schema.names
            if not name.startswith("rerun.controls") and not pa.types.is_timestamp(batch.schema.field(name).type)
        }
        out.append((chunk.entity_path, repr(sorted(values.items()))))
    return sorted(out)


def _send(path: Path, runs: dict[str, Any] = RUNS) -> None:
    rec = open_recording(recording_name="layout", save=path)
    layouts.send_layout(rec, runs)
    close_recording(rec)


def test_a_kept_layout_is_the_blueprint_rerun_sends(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    blueprint = streams.default_blueprint(list(RUNS), views=RUNS)  # one object: the same view ids both ways
    monkeypatch.setattr(streams, "default_blueprint", lambda *a, **k: blueprint)
    rec = open_recording(recording_name="layout", save=tmp_path / "public.rrd")
    rec.send_blueprint(blueprint, make_active=True, make_default=True)
    close_recording(rec)

    def refused(*args: Any, **kwargs: Any) -> None:
        raise AssertionError("the kept layout went the public way")

    monkeypatch.setattr(rr.RecordingStream, "send_blueprint", refused)
    _send(tmp_path / "built.rrd")  # built now, sent as chunks
    _send(tmp_path / "kept.rrd")  # from this process's memory
    layouts.forget_layouts()
    _send(tmp_path / "disk.rrd")  # from the file on disk
    expected = blueprint_content(tmp_path / "public.rrd")
    assert len(expected) > 40 and any("ViewBlueprint:display_name" in c for _, c in expected)
    for name in ("built", "kept", "disk"):
        assert blueprint_content(tmp_path / f"{name}.rrd") == expected, name


def _counting(monkeypatch: pytest.MonkeyPatch) -> list[int]:
    built: list[int] = []
    build = streams.default_blueprint

    def counted(*args: Any, **kwargs: Any) -> Any:
        built.append(1)
        return build(*args, **kwargs)

    monkeypatch.setattr(streams, "default_blueprint", counted)
    return built


def test_a_layout_is_built_once_per_runs_and_cameras(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    built = _counting(monkeypatch)
    _send(tmp_path / "1.rrd")
    _send(tmp_path / "2.rrd")
    layouts.forget_layouts()  # a new process: the disk has it
    _send(tmp_path / "3.rrd")
    assert len(built) == 1
    assert blueprint_content(tmp_path / "3.rrd") == blueprint_content(tmp_path / "1.rrd")
    _send(tmp_path / "4.rrd", {"runs/b": None, "runs/a": RUNS["runs/a"]})  # another order
    _send(tmp_path / "5.rrd", {**RUNS, "runs/b": ((2.0, 1.0, 1.0), (0.0, 0.0, 0.0))})  # another camera
    assert len(built) == 3
    assert layouts.layout_file(layouts.layout_key(RUNS)).is_file()


def test_a_damaged_layout_file_is_built_again(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    _send(tmp_path / "1.rrd")
    file = layouts.layout_file(layouts.layout_key(RUNS))
    file.write_bytes(file.read_bytes()[:1000])
    layouts.forget_layouts()
    built = _counting(monkeypatch)
    _send(tmp_path / "2.rrd")
    assert len(built) == 1
    assert _names(tmp_path / "2.rrd") == _names(tmp_path / "1.rrd")  # built again: new view ids
    assert len(blueprint_content(tmp_path / "2.rrd")) == len(blueprint_content(tmp_path / "1.rrd"))


def _names(rrd: Path) -> list[str]:
    return sorted(c for _, c in blueprint_content(rrd) if "display_name" in c and "view/" not in c)


def test_the_layouts_on_disk_are_pruned(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(layouts, "LAYOUT_FILES", 2)
    for i in range(4):
        _send(tmp_path / f"{i}.rrd", {f"runs/r{i}": None})
    assert len(list(layouts.layout_file("x").parent.glob("*.rbl"))) == 2


def test_the_public_way_where_the_bindings_differ(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    def missing(app: str) -> Any:
        raise AttributeError("no new_blueprint in this Rerun")

    monkeypatch.setattr(layouts, "_blueprint_stream", missing)
    _send(tmp_path / "public.rrd")
    content = blueprint_content(tmp_path / "public.rrd")
    names = [c for _, c in content if "ViewBlueprint:display_name" in c]
    assert any("robot · a" in c for c in names) and any("robot · b" in c for c in names)
