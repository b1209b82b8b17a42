"""What a recording stream owns: the runs recorded into it (and their cameras), and whether it is closed.

Both live on the stream object itself (no module-level table): a stream that is gone takes its runs
with it, and two streams never share them.
"""

from __future__ import annotations

from typing import cast

import rerun as rr

from zdpin.recording._common import View

_RUNS_ATTR = "_zdpin_runs"
_CLOSED_ATTR = "_zdpin_closed"


def recorded_runs(recording: rr.RecordingStream) -> dict[str, View | None]:
    """The runs recorded into ``recording`` so far, by entity prefix (their cameras as values)."""
    runs = getattr(recording, _RUNS_ATTR, None)
    if runs is None:
        runs = {}
        setattr(recording, _RUNS_ATTR, runs)
    return cast("dict[str, View | None]", runs)


def is_closed(recording: rr.RecordingStream) -> bool:
    """Whether :func:`close` was called on ``recording``."""
    return bool(getattr(recording, _CLOSED_ATTR, False))


def close(recording: rr.RecordingStream) -> None:
    """Flush a recording and close its sinks: the ``.rrd`` file is complete afterwards.

    A closed recording takes no more runs (a :class:`~zdpin.recording.Recorder` on it is an error).
    """
    from zdpin.recording._streams import close_recording

    close_recording(recording)
    setattr(recording, _CLOSED_ATTR, True)
    setattr(recording, _RUNS_ATTR, {})
