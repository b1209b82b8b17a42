"""The files of chunks of the robot cache: written whole, read back as the same chunks, refused when damaged."""

from __future__ import annotations

import json
import os
from pathlib import Path

import numpy as np
import pytest
import rerun as rr

from zdpin.recording._cachefiles import CHUNKS, read_chunks, write_chunks
from zdpin.recording._urdf import _static_chunk


def _chunks() -> list[rr.chunk.Chunk]:
    mesh = rr.Mesh3D(vertex_positions=np.eye(3, dtype=np.float32), triangle_indices=np.array([[0, 1, 2]]))
    return [_static_chunk("/robot/mesh", mesh), _static_chunk("/robot/visual", rr.CoordinateFrame("link1"))]


def _same(a: list[rr.chunk.Chunk], b: list[rr.chunk.Chunk]) -> bool:
    return len(a) == len(b) and all(
        x.id == y.id
        and x.entity_path == y.entity_path
        and x.to_record_batch().equals(y.to_record_batch(), check_metadata=True)
        for x, y in zip(a, b, strict=True)
    )


def test_chunks_come_back_as_they_went_with_the_record(tmp_path: Path) -> None:
    file = tmp_path / f"arm{CHUNKS}"
    chunks = _chunks()
    write_chunks(file, chunks, root="base_link", joints=[{"name": "j1"}])
    back, batches, record = read_chunks(file)
    assert _same(back, chunks)
    assert [b.num_rows for b in batches] == [1, 1]
    assert record["root"] == "base_link" and record["joints"] == [{"name": "j1"}]
    assert record["bytes"] == file.stat().st_size and len(record["segments"]) == 2
    assert not [f for f in tmp_path.iterdir() if f.name.startswith(".")]  # no temporary file left


def test_no_chunks_is_a_file_too(tmp_path: Path) -> None:
    file = tmp_path / f"empty{CHUNKS}"
    write_chunks(file, [])
    assert read_chunks(file)[0] == [] and file.stat().st_size == 0


def test_a_damaged_file_or_record_is_refused(tmp_path: Path) -> None:
    file = tmp_path / f"arm{CHUNKS}"
    write_chunks(file, _chunks())
    record = file.with_suffix(".json")
    kept = json.loads(record.read_text())
    for bad in (
        {**kept, "segments": kept["segments"][:1]},  # a chunk left out
        {**kept, "segments": [[0, 10], kept["segments"][1]]},  # not where a chunk is
        {**kept, "segments": [kept["segments"][0], [kept["bytes"], 100]]},  # beyond the file
        {**kept, "segments": [[-8, 16], kept["segments"][1]]},  # before it
        {"bytes": kept["bytes"]},  # not a record
    ):
        record.write_text(json.dumps(bad))
        with pytest.raises(ValueError):
            read_chunks(file)
    record.write_text(json.dumps(kept))
    short = tmp_path / "short"
    short.write_bytes(file.read_bytes()[:-8])
    os.replace(short, file)
    with pytest.raises(ValueError, match="not whole"):
        read_chunks(file)
    record.unlink()
    with pytest.raises(OSError):
        read_chunks(file)
