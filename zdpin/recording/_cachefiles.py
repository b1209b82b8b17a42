"""The files of the chunk caches beside the mesh cache (``robots/``, ``layouts/``).

Each cached file has a record beside it, ``<name>.json``, with its size and number of chunks (and
whatever else the cache keeps with them): a file cut short (a full disk, a process killed while
writing) is not taken for whole, even where a reader reads it without complaint. Each folder keeps
its most recently used files.

The robot cache's files are files of chunks (``<name>.chunks``, :func:`write_chunks`): each chunk's
Arrow record batch (as :meth:`rerun.chunk.Chunk.to_record_batch` gives it: its ids, entity path and
components) as an uncompressed Arrow IPC stream of its own, one after the other, the offset and
length of each in the record. Mapped into memory and read back with
:meth:`rerun.chunk.Chunk.from_record_batch`, the Panda's 34 chunks (4.3 MB) cost a new process
about 3.5 ms, where Rerun's ``.rrd`` reader (decompressing and decoding a recording's messages)
took about 10 (docs/performance.md, "Stop 29"). The layouts stay ``.rbl`` files (a blueprint
stream as Rerun encodes it): 52 small chunks, which Rerun's reader reads in about half the time of
52 ``from_record_batch`` calls.
"""

from __future__ import annotations

import contextlib
import json
import os
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import pyarrow as pa
import rerun as rr

#: The suffix of a file of chunks.
CHUNKS = ".chunks"


def write_record(file: Path, chunks: int, **extra: Any) -> None:
    """Note ``file``'s size, its number of ``chunks`` and ``extra`` (JSON values) beside it.

    The record is written whole or not at all.

    Raises:
        OSError: The record could not be written.
    """
    record = json.dumps({"chunks": chunks, "bytes": file.stat().st_size, **extra})
    side = file.with_name(f".{file.stem}.{os.getpid()}.json.tmp")
    try:
        side.write_text(record, encoding="utf-8")
        os.replace(side, file.with_suffix(".json"))
    finally:
        with contextlib.suppress(OSError):
            side.unlink()


def read_record(file: Path) -> dict[str, Any]:
    """The record of ``file``, once the file's size is the recorded one.

    Raises:
        OSError: No record, or no file.
        ValueError: A record that is not one, or a file of another size.
    """
    try:
        record = json.loads(file.with_suffix(".json").read_text(encoding="utf-8"))
        size, _ = int(record["bytes"]), int(record["chunks"])
    except (KeyError, TypeError, ValueError, AttributeError) as exc:
        raise ValueError(f"{file.with_suffix('.json')} is not a record") from exc
    if file.stat().st_size != size:
        raise ValueError(f"{file} is not whole")
    return dict(record)


def recorded_chunks(file: Path) -> int:
    """The number of chunks the record of ``file`` names, once its size is the recorded one.

    Raises:
        OSError: No record, or no file.
        ValueError: A record that is not one, or a file of another size.
    """
    return int(read_record(file)["chunks"])


def write_chunks(file: Path, chunks: Sequence[rr.chunk.Chunk], **extra: Any) -> None:
    """Keep ``chunks`` in ``file`` (module docstring) and its record beside it, with ``extra``.

    Each is written whole or not at all (a temporary file beside it, then renamed).

    Raises:
        OSError: A file could not be written.
    """
    tmp = file.with_name(f".{file.stem}.{os.getpid()}.tmp{file.suffix}")
    segments: list[list[int]] = []
    try:
        file.parent.mkdir(parents=True, exist_ok=True)
        with open(tmp, "wb") as fh:
            for chunk in chunks:
                batch = chunk.to_record_batch()
                sink = pa.BufferOutputStream()
                with pa.ipc.new_stream(sink, batch.schema) as writer:
                    writer.write_batch(batch)
                data = sink.getvalue()
                segments.append([fh.tell(), data.size])
                fh.write(data)
        os.replace(tmp, file)
        write_record(file, len(segments), segments=segments, **extra)
    finally:
        with contextlib.suppress(OSError):
            tmp.unlink()


def read_chunks(file: Path) -> tuple[list[rr.chunk.Chunk], list[pa.RecordBatch], dict[str, Any]]:
    """The chunks kept in ``file`` by :func:`write_chunks`, their record batches and the file's record.

    Raises:
        OSError: No file or no record.
        ValueError: A file that is not whole or not one of chunks, or a record that is not one.
    """
    record = read_record(file)
    segments = record.get("segments")
    if not isinstance(segments, list) or len(segments) != record["chunks"]:
        raise ValueError(f"{file.with_suffix('.json')} does not say where its chunks are")
    # mapped, not read: the chunks use the file's pages without a copy, and only those the writer
    # of a recording reads are loaded. A cached file is only ever replaced (a new inode), never
    # written in place, so what a mapping shows does not change while chunks use it.
    try:
        whole = pa.memory_map(str(file)).read_buffer()
    except OSError:  # a file system that cannot map files
        whole = pa.py_buffer(file.read_bytes())
    chunks, batches = [], []
    try:
        for offset, size in segments:
            batch = pa.ipc.open_stream(whole.slice(int(offset), int(size))).read_next_batch()
            (chunk,) = rr.chunk.Chunk.from_record_batch(batch)
            chunks.append(chunk)
            batches.append(batch)
    except (pa.ArrowException, TypeError, IndexError) as exc:
        raise ValueError(f"{file} is not a file of chunks: {exc}") from exc
    if len(whole) != record["bytes"]:
        raise ValueError(f"{file} changed while it was read")
    return chunks, batches, record


def mark_used(file: Path) -> None:
    """Note that ``file`` was used now: :func:`prune` removes it last."""
    with contextlib.suppress(OSError):
        os.utime(file)


def prune(folder: Path, suffix: str, keep: int, former: str | None = None) -> None:
    """Remove all but the ``keep`` most recently used ``*<suffix>`` files of ``folder`` (and their records).

    Every ``*<former>`` file (a format no longer read) goes too, with its record. Names starting
    with a dot (a writer's temporary files) are left alone.
    """
    if former is not None:
        for old in folder.glob(f"*{former}"):
            for f in (old, old.with_suffix(".json")):
                with contextlib.suppress(OSError):
                    f.unlink()
    with contextlib.suppress(OSError):
        files = [f for f in folder.glob(f"*{suffix}") if not f.name.startswith(".")]
        files.sort(key=lambda f: f.stat().st_mtime_ns, reverse=True)
        for old in files[keep:]:
            for f in (old, old.with_suffix(".json")):
                with contextlib.suppress(OSError):
                    f.unlink()
