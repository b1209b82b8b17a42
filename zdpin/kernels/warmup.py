"""Filling numba's on-disk cache: :func:`fill` (here and now) and :func:`fill_in_background`.

The first compilation of the kernels takes 20–50 s of one core (``pip install .`` does it while it builds
the wheel, see ``hatch_build.py``); numba keeps the machine code on disk (beside the sources, or in
``NUMBA_CACHE_DIR``) and later processes load it in well under a second. ``engine="auto"`` never waits
for it: when the cache is not filled it runs the numpy engine and starts :func:`fill_in_background`, a
detached process at the lowest CPU priority that compiles into the cache and exits; a later run finds
the cache filled and uses the kernels.
"""

from __future__ import annotations

import contextlib
import hashlib
import os
import subprocess
import sys
import tempfile
import time
import warnings
from collections.abc import Iterable
from pathlib import Path
from typing import IO, Any

#: Set to ``0`` to keep ``engine="auto"`` from starting the background compilation.
BACKGROUND_VARIABLE = "ZDPIN_BACKGROUND_COMPILE"
#: The longest the background compilation waits for the process that started it to end [s].
PARENT_WAIT = 60.0
#: The children started here: each holds the write end of its stdin pipe open until this process ends.
_STARTED: list[subprocess.Popen[bytes]] = []


def entry_points() -> dict[str, Any]:
    """The kernels that Python calls, by name (numba dispatchers; each is cached with its callees in it)."""
    from zdpin.kernels.chain import run_block
    from zdpin.kernels.diagnostics import block_diagnostics
    from zdpin.kernels.tick import advance, correct, tick, tick_at

    functions: tuple[Any, ...] = (tick, tick_at, correct, advance, block_diagnostics, run_block)
    return {fn.py_func.__name__: fn for fn in functions}


def signatures() -> dict[str, tuple[Any, ...]]:
    """The argument types the engine calls each entry point with (C-contiguous float64 arrays).

    :func:`compile_entry_points` compiles these without running anything; a test checks that a real
    run (:func:`fill`) needs no other.
    """
    from numba import types

    vec, mat = types.Array(types.float64, 1, "C"), types.Array(types.float64, 2, "C")
    return {
        "tick": (vec, mat, vec, vec),
        "tick_at": (vec, mat, vec, vec, vec, vec),
        "correct": (vec, mat, vec),
        "advance": (vec, mat, vec),
        "block_diagnostics": (vec, types.int64, types.boolean, mat),
        "run_block": (vec, vec, vec, types.int64, types.int64, mat, vec, mat),
    }


#: What the bar says while the kernels compile (a cache without them: an editable install, another CPU).
COMPILING = "compiling the numba kernels for this machine (once, 20-50 s; numba keeps them on disk)"


def compile_entry_points(names: Iterable[str] | None = None, progress: bool | None = False) -> float:
    """Compile (or load from the cache) the entry points ``names`` (all by default) for :func:`signatures`.

    Returns the seconds it took. Needs numpy and numba only (no robot, no Pinocchio): what the
    wheel's build runs to ship the kernels compiled (``hatch_build.py``). When some of them are
    not in numba's cache, a progress bar (``progress``: True, False or None for "on a terminal", as
    :attr:`~zdpin.control.RunOptions.progress`) shows the compilation, kernel by kernel, from its start;
    loading from the cache shows nothing.
    """
    t0 = time.perf_counter()
    functions, types = entry_points(), signatures()
    todo = list(types if names is None else names)
    bar = None
    if progress is not False and missing(todo):
        from tqdm.auto import tqdm

        bar = tqdm(
            total=len(todo), desc=COMPILING, unit="kernel", leave=False, disable=None if progress is None else False
        )
        bar.refresh()  # shown now: the first kernel alone takes seconds
    try:
        for name in todo:
            if bar is not None:
                bar.set_postfix_str(name)
            functions[name].compile(types[name])
            if bar is not None:
                bar.update(1)
    finally:
        if bar is not None:
            bar.close()
    return time.perf_counter() - t0


def missing(names: Iterable[str] | None = None) -> list[str]:
    """The entry points (of ``names``, all by default) that numba's cache lacks for this source and CPU.

    It computes numba's own cache key (the signature, this machine's target and CPU features, the
    function's bytecode) and looks it up in the index, through private attributes: any surprise
    there counts them all as missing.
    """
    types = signatures()
    todo = list(types if names is None else names)
    try:
        functions = entry_points()
        codegen = next(iter(functions.values())).targetctx.codegen()
        out = []
        for name in todo:
            cache = functions[name]._cache
            if cache._index_key(types[name], codegen) not in cache._cache_file._load_index():
                out.append(name)
        return out
    except Exception:
        return todo


def cached() -> bool:
    """Whether numba's cache holds machine code of every entry point for this source, numba and CPU."""
    return not missing()


def fill(progress: bool | None = False) -> float:
    """Compile (or load from the cache) every kernel entry point; returns the seconds it took.

    ``progress`` shows the compilation (:func:`compile_entry_points`), which comes first; one short
    run of the numba engine with the second-order update (``tick``, ``correct``, ``advance``,
    ``block_diagnostics``) and one controller tick (``tick_at``) then reach them all.
    """
    import numpy as np

    from zdpin.control import RunOptions, run
    from zdpin.errors import ZdpinWarning
    from zdpin.kernels.engine import CompiledTick
    from zdpin.kernels.tick import TickSettings
    from zdpin.paths import Circle
    from zdpin.robot import load_robot
    from zdpin.solvers import make_solver

    t0 = time.perf_counter()
    compile_entry_points(progress=progress)  # every signature, with a bar if it compiles; the run below finds them
    robot = load_robot("planar3")
    q0 = robot.check_q(robot.neutral()) + 0.3
    path = Circle(robot.fk(q0), 0.05, 1.0)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ZdpinWarning)
        opts = RunOptions(duration=0.003, progress=False, engine="numba", joint_update="second-order")
        run(robot, path, "edtzd-k", q0=q0, options=opts)
        tick = CompiledTick(robot, make_solver("pinv", tau=opts.period), TickSettings(tau=opts.period, steps=10))
        tick.reset(q0)
        tick.step(q0, robot.fk(q0), np.zeros(robot.m))
    return time.perf_counter() - t0


def lock_path() -> Path:
    """The lock file of the background compilation for this numba cache, these sources and this numba.

    One per ``NUMBA_CACHE_DIR`` (or none), source folder, interpreter and numba version, in the
    temporary directory: two processes that would fill the same cache share it. It also keeps
    the error of a background compilation that failed (see :func:`last_failure`).
    """
    from importlib.metadata import PackageNotFoundError, version

    try:
        numba_version = version("numba")
    except PackageNotFoundError:
        numba_version = ""
    here = Path(__file__).resolve().parent
    key = f"{os.environ.get('NUMBA_CACHE_DIR', '')}|{here}|{sys.executable}|{numba_version}"
    digest = hashlib.sha256(key.encode()).hexdigest()[:16]
    return Path(tempfile.gettempdir()) / f"zdpin-kernels-{digest}.lock"


def try_lock() -> IO[Any] | None:
    """The lock file, opened and locked, or None when another process holds it or it cannot be opened."""
    try:
        import fcntl

        handle = open(lock_path(), "a")  # noqa: SIM115 (held until the process exits)
    except (ImportError, OSError):  # not POSIX, or a temporary directory we cannot write
        return None
    try:
        fcntl.flock(handle.fileno(), fcntl.LOCK_EX | fcntl.LOCK_NB)
    except OSError:
        handle.close()
        return None
    return handle


def filling() -> bool:
    """Whether a background compilation holds the lock now (False where there are no file locks)."""
    if os.name != "posix" or not lock_path().exists():
        return False
    handle = try_lock()
    if handle is None:
        return os.access(lock_path(), os.W_OK)  # held, not merely unwritable
    handle.close()
    return False


def last_failure() -> str | None:
    """The error of the last background compilation for this cache if it failed (then none is started again).

    ``python -m zdpin.kernels`` shows the error in full and, once it succeeds, clears it.
    """
    try:
        text = lock_path().read_text(encoding="utf-8").strip()
    except OSError:
        return None
    return text or None


def run_background(after_parent: bool = False) -> int:
    """The body of ``python -m zdpin.kernels --background``: lowest priority, the lock, :func:`fill`.

    Exits at once (0) when another process holds the lock; a failure is written into the lock
    file (exit status 1) so that ``engine="auto"`` stops starting compilations that fail. With
    ``after_parent`` (what :func:`fill_in_background` asks for), it compiles once its stdin is
    closed, i.e. once the process that started it has ended (at most :data:`PARENT_WAIT` later), so
    that it never competes with that run for the CPU.
    """
    lower_priority()
    lock = try_lock()
    if lock is None:
        return 0
    with lock:
        if after_parent:
            wait_for_eof(sys.stdin.buffer, PARENT_WAIT)
        try:
            fill()
        except Exception as exc:
            lock.truncate(0)
            lock.write(f"failed: {type(exc).__name__}: {exc}\n")
            lock.flush()
            return 1
    return 0


def wait_for_eof(stream: IO[bytes], timeout: float) -> None:
    """Read ``stream`` until it ends (its writer closed it) or ``timeout`` seconds have passed."""
    import select

    deadline = time.monotonic() + timeout
    with contextlib.suppress(OSError, ValueError):
        while (left := deadline - time.monotonic()) > 0:
            readable, _, _ = select.select([stream], [], [], left)
            if readable and not os.read(stream.fileno(), 4096):
                return


def clear_failure() -> None:
    """Forget a failed background compilation (after a successful :func:`fill`)."""
    with contextlib.suppress(OSError):
        lock_path().write_text("", encoding="utf-8")


def fill_in_background() -> subprocess.Popen[bytes] | None:
    """Start ``python -m zdpin.kernels --background``, detached, unless one is running or it is switched off.

    The child lowers its own priority (nice 19, and Linux's idle scheduling class), takes the lock
    of :func:`lock_path` (or exits at once when another holds it), waits for this process to end
    (its stdin is a pipe this process holds; at most :data:`PARENT_WAIT` s), runs :func:`fill` and
    exits; its output goes nowhere. ``ZDPIN_BACKGROUND_COMPILE=0`` switches it off; nothing is started after
    a background compilation for this cache failed (:func:`last_failure`).

    Returns:
        The child (the caller need not wait for it), or None when nothing was started (also where
        there are no POSIX file locks to keep it to one at a time).
    """
    if os.name != "posix" or os.environ.get(BACKGROUND_VARIABLE, "1") == "0":
        return None
    if filling() or last_failure() is not None:
        return None
    # the child must import this zdpin (an installed copy, or a source tree on sys.path): `-m` puts
    # its working directory first on sys.path, so it starts in the folder that holds this package
    here = str(Path(__file__).resolve().parents[2])
    env = {**os.environ, "PYTHONPATH": os.pathsep.join(p for p in (here, os.environ.get("PYTHONPATH", "")) if p)}
    try:
        child = subprocess.Popen(
            [sys.executable, "-m", "zdpin.kernels", "--background", "--after-parent"],
            stdin=subprocess.PIPE,  # never written: it closes when this process ends
            stdout=subprocess.DEVNULL,
            stderr=subprocess.DEVNULL,
            env=env,
            cwd=here,
            close_fds=True,
            start_new_session=True,  # not in the caller's process group: Ctrl-C there does not stop it
        )
    except OSError:
        return None
    _STARTED.append(child)
    return child


def lower_priority() -> None:
    """This process at the lowest CPU priority (nice 19; Linux: the idle scheduling class too)."""
    with contextlib.suppress(OSError, AttributeError):
        os.nice(19)
    with contextlib.suppress(OSError, AttributeError):
        os.sched_setscheduler(0, os.SCHED_IDLE, os.sched_param(0))
