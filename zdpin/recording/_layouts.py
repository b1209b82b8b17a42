"""The default blueprint kept as chunks: a layout sent again costs a third of building it.

Rerun's Python API builds a blueprint one ``log`` call per view, container, property and override
(a one-run layout: 52 calls, about 7 of the 10 ms it costs to send). The same layout (the same run
prefixes in the same order, the same cameras) is the same chunks, so they are kept: the last few
in this process, and on disk beside the mesh cache (``layouts/<key>.rbl``, with its size and
number of chunks in ``<key>.json``; at most :data:`LAYOUT_FILES`), the key naming the layout,
Rerun's version and the source of the modules that draw it. A kept layout goes into a new
blueprint stream as chunks and is sent as ``send_blueprint`` sends one, active and default.

That takes two functions of Rerun's bindings which its ``send_blueprint`` itself calls
(``new_blueprint``, ``send_blueprint``) and a private constructor of ``RecordingStream``: where any
of them fails, the layout is built and sent by the public API instead (the tests hold both ways
to the same blueprint).
"""

from __future__ import annotations

import contextlib
import hashlib
import os
import tempfile
import warnings
from collections import OrderedDict
from collections.abc import Mapping
from functools import lru_cache
from pathlib import Path
from typing import Any

import rerun as rr

from zdpin.recording._cachefiles import mark_used, prune, recorded_chunks, write_record
from zdpin.recording._common import View
from zdpin.recording._meshes import mesh_cache_dir

#: Layouts kept on disk (the most recently used).
LAYOUT_FILES = 64
#: Layouts kept in this process (each ~50 chunks, ~0.2 MB for one run).
_MEMORY_MAX = 8
_MEMORY: OrderedDict[str, list[rr.chunk.Chunk]] = OrderedDict()
#: The modules whose source decides what a default blueprint holds.
_SOURCES = ("_streams.py", "_common.py", "_layouts.py")


@lru_cache(maxsize=1)
def _source_digest() -> str:
    here = Path(__file__).parent
    digest = hashlib.sha256()
    for name in _SOURCES:
        with contextlib.suppress(OSError):
            digest.update((here / name).read_bytes())
    return digest.hexdigest()


def layout_key(runs: Mapping[str, View | None]) -> str:
    """The key of the default blueprint of ``runs`` (prefixes in order, their cameras)."""
    text = f"{rr.__version__}|{_source_digest()}|{list(runs.items())!r}"
    return hashlib.sha256(text.encode()).hexdigest()[:32]


def layout_file(key: str) -> Path:
    """Where the layout ``key`` is kept on disk: ``layouts/<key>.rbl`` beside the mesh cache."""
    return mesh_cache_dir().parent / "layouts" / f"{key}.rbl"


def forget_layouts() -> None:
    """Forget the layouts kept in this process (``clear_caches``: what a new process knows)."""
    _MEMORY.clear()


def _application_id(recording: rr.RecordingStream) -> str:
    from rerun.recording_stream import get_application_id

    app = get_application_id(recording=recording)
    if app is None:
        raise ValueError("the recording has no application id")
    return str(app)


def _blueprint_stream(app: str) -> Any:
    """A new blueprint stream of Rerun's (no sink yet: what is sent into it waits for one)."""
    import rerun_bindings as bindings
    from rerun.recording_stream import RecordingStream

    native = bindings.new_blueprint(application_id=app, make_default=False, make_thread_default=False)
    return RecordingStream._from_native(native)


def _chunks_of(data: bytes, folder: Path | None = None) -> list[rr.chunk.Chunk]:
    """The chunks of a blueprint stream's bytes (an ``.rbl``), read through a file in ``folder``."""
    fd, name = tempfile.mkstemp(suffix=".rbl", dir=folder)
    try:
        with os.fdopen(fd, "wb") as fh:
            fh.write(data)
        return _read(Path(name))
    finally:
        with contextlib.suppress(OSError):
            os.unlink(name)


def _read(file: Path, expected: int | None = None) -> list[rr.chunk.Chunk]:
    """The blueprint chunks of ``file``; with ``expected`` (its recorded number), only if it has them all.

    Raises:
        ValueError: Not the recorded number of chunks (a file cut short, say).
    """
    with warnings.catch_warnings():  # a damaged file (no footer) is built again, not warned about
        warnings.simplefilter("ignore")
        reader = rr.chunk.RrdReader(file)
        (store,) = reader.blueprints()
        chunks = list(reader.stream(store=store))
    if expected is not None and len(chunks) != expected:
        raise ValueError(f"{file} is not whole")
    return chunks


def _build(runs: Mapping[str, View | None], app: str) -> tuple[list[rr.chunk.Chunk], bytes]:
    """The default blueprint of ``runs`` built by Rerun's API into a memory stream: its chunks and bytes."""
    from rerun.blueprint.api import create_in_memory_blueprint

    from zdpin.recording._streams import default_blueprint

    memory = create_in_memory_blueprint(application_id=app, blueprint=default_blueprint(list(runs), views=runs))
    data = memory.drain_as_bytes()
    return _chunks_of(data), data


def _keep(key: str, chunks: list[rr.chunk.Chunk]) -> None:
    _MEMORY[key] = chunks
    _MEMORY.move_to_end(key)
    while len(_MEMORY) > _MEMORY_MAX:
        _MEMORY.popitem(last=False)


def _write(file: Path, data: bytes, chunks: int) -> None:
    """Keep ``data`` in ``file``, and its record beside it (:mod:`._cachefiles`).

    Each is written whole or not at all; a folder that cannot be written is left alone.
    """
    try:
        file.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(dir=file.parent, prefix=".", suffix=".tmp")
    except OSError:
        return
    try:
        with os.fdopen(fd, "wb") as fh:
            fh.write(data)
        os.replace(tmp, file)
        write_record(file, chunks)
    except OSError:
        return
    finally:
        with contextlib.suppress(OSError):
            os.unlink(tmp)
    prune(file.parent, ".rbl", LAYOUT_FILES)


def _layout(runs: Mapping[str, View | None], app: str) -> list[rr.chunk.Chunk]:
    """The chunks of the default blueprint of ``runs``: kept in this process, on disk, or built now."""
    key = layout_key(runs)
    chunks = _MEMORY.get(key)
    if chunks is None:
        file = layout_file(key)
        try:
            chunks = _read(file, recorded_chunks(file))
            mark_used(file)
        except Exception:  # missing, damaged, of another format
            chunks, data = _build(runs, app)
            _write(file, data, len(chunks))
    _keep(key, chunks)
    return chunks


def send_layout(recording: rr.RecordingStream, runs: Mapping[str, View | None]) -> None:
    """Send the default blueprint of ``runs`` into ``recording``, active and default (module docstring)."""
    try:
        import rerun_bindings as bindings

        app = _application_id(recording)
        chunks = _layout(runs, app)
        stream = _blueprint_stream(app)
        stream.send_chunks(chunks)
        storage = stream.memory_recording().storage
        bindings.send_blueprint(storage, True, True, recording=recording.to_native())
    except Exception:  # a Rerun whose bindings differ: the public way
        from zdpin.recording._streams import default_blueprint

        recording.send_blueprint(default_blueprint(list(runs), views=runs), make_active=True, make_default=True)
