"""What a recording stream owns: the runs recorded into it (and their cameras), and whether it is closed.

Both live on the stream object itself (no module-level table): a stream that is gone takes its runs
with it, and two streams never share them. Should a Rerun version not allow attributes on its
streams, a table keyed weakly by the stream stands in (the stream still owns its entry's lifetime).
"""

from __future__ import annotations

import weakref
from typing import Any, cast

import rerun as rr

from zdpin.recording._common import View

_RUNS_ATTR = "_zdpin_runs"
_CLOSED_ATTR = "_zdpin_closed"
_BLUEPRINT_ATTR = "_zdpin_blueprint"  # the runs (and cameras) of the last default blueprint sent


_FALLBACK: weakref.WeakKeyDictionary[Any, dict[str, Any]] = weakref.WeakKeyDictionary()


def _get(recording: rr.RecordingStream, name: str) -> Any:
    value = getattr(recording, name, None)
    if value is None:
        try:
            value = _FALLBACK.get(recording, {}).get(name)
        except TypeError:  # not weakly referenceable either
            value = None
    return value


def _set(recording: rr.RecordingStream, name: str, value: Any) -> None:
    try:
        setattr(recording, name, value)
    except (AttributeError, TypeError):
        _FALLBACK.setdefault(recording, {})[name] = value


def recorded_runs(recording: rr.RecordingStream) -> dict[str, View | None]:
    """The runs recorded into ``recording`` so far, by entity prefix (their cameras as values)."""
    runs = _get(recording, _RUNS_ATTR)
    if runs is None:
        runs = {}
        _set(recording, _RUNS_ATTR, runs)
    return cast("dict[str, View | None]", runs)


def blueprint_runs(recording: rr.RecordingStream) -> dict[str, View | None] | None:
    """The runs (and cameras) the last default blueprint sent into ``recording`` showed (None: none sent)."""
    return cast("dict[str, View | None] | None", _get(recording, _BLUEPRINT_ATTR))


def set_blueprint_runs(recording: rr.RecordingStream, runs: dict[str, View | None]) -> None:
    """Note that the default blueprint of ``runs`` was sent into ``recording``."""
    _set(recording, _BLUEPRINT_ATTR, dict(runs))


def is_closed(recording: rr.RecordingStream) -> bool:
    """Whether :func:`close` was called on ``recording``."""
    return bool(_get(recording, _CLOSED_ATTR))


def close(recording: rr.RecordingStream) -> None:
    """Flush a recording and close its sinks: the ``.rrd`` file is complete afterwards.

    A closed recording takes no more runs (a :class:`~zdpin.recording.Recorder` on it is an error).
    """
    from zdpin.recording._streams import close_recording

    close_recording(recording)
    _set(recording, _CLOSED_ATTR, True)
    _set(recording, _RUNS_ATTR, {})
