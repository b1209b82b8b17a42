"""Stream runs into Rerun recordings: the animated robot, both paths, every signal.

The only module of zdpin that imports rerun. A :class:`Recorder` is a sink of the MVN loop
(:func:`zdpin.control.run`): it logs the robot's URDF, the desired path and the settings once
(static), then sends each block of steps with ``send_columns`` (a few calls per block, not one
``log`` per step, columns made without per-step Python) on the ``time`` timeline [s] (step k at
t = k τ), so a connected viewer fills in while the run goes.

Entities of one run, under its prefix ``P`` (``runs/<solver>`` by default)::

    P/robot/...               URDF visuals (COLLADA as triangles, see collada_triangles), fixed and
                              locked joints (static)
    P/robot/joints/<joint>    each moving joint's Transform3D (its URDF frame names on every row)
    P/path                    desired path (static line strip, r_d at every step up to 100 000)
    P/ee, P/target            the tip and the target markers
    P/trace                   the tip's trace (shown up to the time cursor)
    P/series                  every plotted series, a component each (zdpin.Series:<field>), with
                              its legends (static <field>_names):
        log10_norm            log10 ‖ε‖ (Rerun plots have no log axis; ‖ε‖ itself is the norm of ε)
        eps                   ε per axis [m]
        q, qdot               one series per moving joint [rad, rad/s]
        limit_margin          distance of each limited joint to its nearest limit
        residuals             the solver residuals of zdpin.diagnostics (zd once: it is penrose2)
        conditioning          σ_min(J), manipulability
        command               velocity-limit scale, damped-fallback flag, null-space velocity
    P/signals/<name>          any other series of the run (Scalars), e.g. the noise applied
    P/events                  text log: near-singularity entered/left, joint limits, divergence, end
    P/settings, P/summary     text documents (also sent as recording properties)

One entity for the plots costs one row id and one time a step for all of them (an entity each made
planar5's S1 recording 394 B a step, against 326 B); the default blueprint maps each view onto its
component. :func:`read_scalars` reads a plot by its name, ``P/error/eps``, ``P/joints/q``, ...
(the entity each had of its own before).

Every plotted series has every step. The 3-D drawings (robot, trace, tip, target) are logged once
they have moved a visible amount (``robot_tolerance`` 1 mrad, ``trace_spacing`` 1 mm; the robot and
the two markers also at the end of every send), so no drawing is ever further than that from the
run; 0 logs every step.

Several recorders can share one recording (different prefixes) to compare runs side by side.
:func:`open_recording` makes a stream with its own recording id that saves, spawns the native
viewer, connects to a running one or serves the web viewer; :func:`show_notebook` shows a saved
recording in Jupyter, offline.
"""

from __future__ import annotations

import os

# zdpin reports a recording that cannot be written itself, in one line naming the file; Rerun's own
# log lines about the same failure (its file sink and stream flush) are off unless RUST_LOG is set.
os.environ.setdefault("RUST_LOG", "warn,re_log_encoding=off,re_sdk::recording_stream=off")

from zdpin.recording._common import APPLICATION_ID, TIME, View, run_label
from zdpin.recording._meshes import Triangles, collada_triangles, mesh3d, mesh_cache_dir
from zdpin.recording._read import read_scalar_rows, read_scalars, runs_in, show_notebook
from zdpin.recording._recorder import Recorder, send_default_blueprint
from zdpin.recording._runs import close as close_recording
from zdpin.recording._runs import is_closed, recorded_runs
from zdpin.recording._streams import (
    default_blueprint,
    open_recording,
    open_recording_from_args,
)
from zdpin.recording._streams import wait_for_viewers as wait_for_viewers
from zdpin.recording._urdf import clear_caches

__all__ = [
    "APPLICATION_ID",
    "TIME",
    "Recorder",
    "Triangles",
    "View",
    "clear_caches",
    "close_recording",
    "collada_triangles",
    "default_blueprint",
    "is_closed",
    "mesh3d",
    "mesh_cache_dir",
    "open_recording",
    "open_recording_from_args",
    "read_scalar_rows",
    "read_scalars",
    "recorded_runs",
    "run_label",
    "runs_in",
    "send_default_blueprint",
    "show_notebook",
]
