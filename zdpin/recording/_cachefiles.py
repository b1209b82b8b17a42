"""The files of the chunk caches beside the mesh cache (``robots/``, ``layouts/``).

Each cached file of chunks has a record beside it, ``<name>.json``, with its size and number of
chunks: a file cut short (a full disk, a process killed while writing) is not taken for whole, even
where Rerun's reader reads it without complaint. Each folder keeps its most recently used files.
"""

from __future__ import annotations

import contextlib
import json
import os
from pathlib import Path


def write_record(file: Path, chunks: int) -> None:
    """Note ``file``'s size and its number of ``chunks`` beside it, written whole or not at all.

    Raises:
        OSError: The record could not be written.
    """
    record = json.dumps({"chunks": chunks, "bytes": file.stat().st_size})
    side = file.with_name(f".{file.stem}.{os.getpid()}.json.tmp")
    try:
        side.write_text(record, encoding="utf-8")
        os.replace(side, file.with_suffix(".json"))
    finally:
        with contextlib.suppress(OSError):
            side.unlink()


def recorded_chunks(file: Path) -> int:
    """The number of chunks the record of ``file`` names, once its size is the recorded one.

    Raises:
        OSError: No record, or no file.
        ValueError: A record that is not one, or a file of another size.
    """
    try:
        record = json.loads(file.with_suffix(".json").read_text(encoding="utf-8"))
        size, chunks = int(record["bytes"]), int(record["chunks"])
    except (KeyError, TypeError) as exc:
        raise ValueError(f"{file.with_suffix('.json')} is not a record") from exc
    if file.stat().st_size != size:
        raise ValueError(f"{file} is not whole")
    return chunks


def mark_used(file: Path) -> None:
    """Note that ``file`` was used now: :func:`prune` removes it last."""
    with contextlib.suppress(OSError):
        os.utime(file)


def prune(folder: Path, suffix: str, keep: int) -> None:
    """Remove all but the ``keep`` most recently used ``*<suffix>`` files of ``folder`` (and their records).

    Names starting with a dot (a writer's temporary files) are left alone.
    """
    with contextlib.suppress(OSError):
        files = [f for f in folder.glob(f"*{suffix}") if not f.name.startswith(".")]
        files.sort(key=lambda f: f.stat().st_mtime_ns, reverse=True)
        for old in files[keep:]:
            for f in (old, old.with_suffix(".json")):
                with contextlib.suppress(OSError):
                    f.unlink()
