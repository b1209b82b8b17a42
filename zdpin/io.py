"""Result files: JSON records and per-step time series (.npz, .csv, .mat), written atomically.

Every file is written to a temporary file in the target folder and renamed over the target, so a
crash never leaves a half-written file where a complete one stood.
"""

from __future__ import annotations

import contextlib
import json
import math
import os
import tempfile
from collections.abc import Iterator
from pathlib import Path
from typing import IO, Any

import numpy as np

from zdpin.control import RunResult
from zdpin.errors import ConfigError

EXPORT_FORMATS = (".npz", ".csv", ".mat")


def check_writable(path: str | os.PathLike[str], what: str = "output") -> Path:
    """Fail early (before a run) when ``path`` cannot be written: its folder is missing or read-only."""
    p = Path(path)
    folder = p.parent if str(p.parent) else Path(".")
    if p.is_dir():
        raise ConfigError(f"{what} path {p} is a directory, expected a file")
    if not folder.is_dir():
        raise ConfigError(f"cannot write {what} {p}: folder {folder} does not exist")
    try:
        with tempfile.NamedTemporaryFile(dir=folder, prefix=".zdpin-check-"):
            pass
    except OSError as exc:
        raise ConfigError(f"cannot write {what} {p}: {exc.strerror or exc}") from exc
    return p


def check_writable_dir(path: str | os.PathLike[str], what: str = "output folder") -> Path:
    """Create ``path`` if needed and check that files can be written in it."""
    p = Path(path)
    try:
        p.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise ConfigError(f"cannot create {what} {p}: {exc.strerror or exc}") from exc
    check_writable(p / "probe", what)
    return p


@contextlib.contextmanager
def atomic_open(path: str | os.PathLike[str], mode: str = "w") -> Iterator[IO[Any]]:
    """Open a temporary file beside ``path``; on success rename it over ``path``."""
    target = Path(path)
    fd, tmp = tempfile.mkstemp(dir=target.parent if str(target.parent) else ".", prefix=f".{target.name}.")
    umask = os.umask(0)
    os.umask(umask)
    os.chmod(tmp, 0o666 & ~umask)  # mkstemp makes 0600; a result file gets the usual permissions
    try:
        with os.fdopen(fd, mode, encoding=None if "b" in mode else "utf-8") as fh:
            yield fh
        os.replace(tmp, target)
    except BaseException:
        with contextlib.suppress(OSError):
            os.unlink(tmp)
        raise


def _json_default(obj: Any) -> Any:
    if isinstance(obj, np.ndarray):
        return obj.tolist()
    if isinstance(obj, np.generic):
        return obj.item()
    if isinstance(obj, Path):
        return str(obj)
    raise TypeError(f"not JSON serialisable: {type(obj).__name__}")


def _finite(obj: Any) -> Any:
    """Replace NaN/inf floats by None so the JSON is standard."""
    if isinstance(obj, float):
        return obj if math.isfinite(obj) else None
    if isinstance(obj, dict):
        return {k: _finite(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_finite(v) for v in obj]
    return obj


def write_json(path: str | os.PathLike[str], data: Any) -> Path:
    """Write JSON atomically (NaN and inf become null)."""
    text = json.dumps(_finite(json.loads(json.dumps(data, default=_json_default))), indent=2)
    with atomic_open(path) as fh:
        fh.write(text + "\n")
    return Path(path)


def timeseries(result: RunResult) -> dict[str, np.ndarray]:
    """Every per-step array of a run as flat columns: name → (N + 1,) or (N + 1, k)."""
    cols: dict[str, np.ndarray] = {
        "t": result.t,
        "q": result.q,
        "qdot": result.qdot,
        "f": result.f,
        "r_d": result.r_d,
        "rdot_d": result.rdot_d,
        "eps": result.eps,
        "error_norm": result.error_norm,
        "sigma_min": result.sigma_min,
        "manipulability": result.manipulability,
        "velocity_scale": result.scale,
        "damped": result.damped.astype(float),
    }
    cols.update({f"residual_{k}": v for k, v in result.residuals.items()})
    return cols


def export_timeseries(result: RunResult, path: str | os.PathLike[str]) -> Path:
    """Write the run's per-step time series as ``.npz``, ``.csv`` or ``.mat`` (by the suffix)."""
    p = Path(path)
    suffix = p.suffix.lower()
    if suffix not in EXPORT_FORMATS:
        raise ConfigError(f"unknown export format {p.suffix!r} for {p}; use one of: {', '.join(EXPORT_FORMATS)}")
    if result.t.size == 0 and result.steps_done:
        raise ConfigError("this run was streamed (keep_arrays=False): there are no per-step arrays to export")
    cols = timeseries(result)
    if suffix == ".npz":
        with atomic_open(p, "wb") as fh:
            np.savez_compressed(fh, **cols)  # type: ignore[arg-type]
    elif suffix == ".mat":
        from scipy.io import savemat

        with atomic_open(p, "wb") as fh:
            savemat(fh, {k: np.atleast_2d(v.T).T if v.ndim == 1 else v for k, v in cols.items()})
    else:
        names: list[str] = []
        blocks = []
        for name, v in cols.items():
            arr = v.reshape(v.shape[0], -1)
            names += [name] if arr.shape[1] == 1 and v.ndim == 1 else [f"{name}_{i}" for i in range(arr.shape[1])]
            blocks.append(arr)
        table = np.hstack(blocks) if blocks else np.empty((0, 0))
        with atomic_open(p) as fh:
            np.savetxt(fh, table, delimiter=",", header=",".join(names), comments="", fmt="%.17g")
    return p
