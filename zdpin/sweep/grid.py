"""Sweep grids: the parameters of a point, axes and their Cartesian product, point keys.

A grid is one or more *products*, each a mapping ``parameter → values``; every product is the
Cartesian product of its axes, and the grid is the union of its products in order (points that
come out identical are kept once). A point is a dict with every name of :data:`PARAMS`
(``None`` where the point leaves the default of the run to the library).

A ``scenario`` point (docs/theory.md#scenarios) takes the robot, q_0, the square path, T and κ of the preset.
Its solver, τ and h are the grid's where given; the rest come from the preset's runs, one point
per run: ``scenario=S2`` alone is the chapter's four S2 runs, ``scenario=S2, solver=edtzd-k``
its two ``edtzd-k`` runs (τ = 10 ms and 1 ms), ``scenario=S1, tau=1e-2`` the four S1 models at
τ = 10 ms.

For solvers without a gain (trait ``has_gain`` false: ``newton`` with h = 1 fixed, ``pinv``,
``dls``) h and γ are dropped from the point, so a ``solver × h`` product runs them once.
"""

from __future__ import annotations

import hashlib
import itertools
import json
import math
import os
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from zdpin.errors import ConfigError, UnknownNameError

Point = dict[str, Any]


@dataclass(frozen=True)
class Param:
    """A parameter of a sweep point.

    Attributes:
        kind: ``str``, ``float`` or ``vector`` (a list of floats).
        default: The value of a point that does not set it (``None``: the library's default).
        help: One line for the documentation.
    """

    kind: str
    default: Any
    help: str


PARAMS: dict[str, Param] = {
    "scenario": Param("str", None, "a preset of docs/theory.md#scenarios (S1, S2): robot, q0, square path, T and κ"),
    "robot": Param("str", "planar5", "a named arm (`zdpin robots`) or a URDF path"),
    "task": Param("str", None, "planar, position or pose (default per robot)"),
    "frame": Param("str", None, "task frame (default: the robot's tool frame)"),
    "q0": Param("vector", None, "start configuration [rad] (default: the robot's reference)"),
    "path": Param("str", "circle", "square, circle, line, lissajous or figure8, placed at the start"),
    "size": Param("float", None, "square side, circle radius, line length, Lissajous amplitude [m]"),
    "period": Param("float", None, "period of the path [s] (default: the duration)"),
    "plane": Param("str", "xy", "plane of the path for 3-D tasks (xy, xz, yz)"),
    "duration": Param("float", 10.0, "run duration T [s]"),
    "solver": Param("str", "tdtzd-u", "pseudoinverse model (`zdpin solvers`)"),
    "tau": Param("float", 1e-3, "sampling period τ [s]"),
    "h": Param("float", None, "step size h = τγ (default: the solver's)"),
    "gamma": Param("float", None, "ZD gain γ [1/s], instead of h"),
    "kappa": Param("float", 0.0, "position-feedback gain κ [1/s]"),
    "on_singular": Param("str", "damp", "near a singularity: damp, continue or stop"),
}
PARAM_NAMES = tuple(PARAMS)
_SCENARIO_SETS = ("robot", "task", "frame", "q0", "path", "size", "period", "plane")
_POLICIES = ("damp", "continue", "stop")


# -- values ------------------------------------------------------------------------------------


def _check_name(name: str) -> str:
    if name not in PARAMS:
        raise UnknownNameError(f"unknown sweep parameter {name!r}; parameters: {', '.join(PARAM_NAMES)}")
    return name


def _float(name: str, value: Any) -> float:
    if isinstance(value, bool):
        raise ConfigError(f"{name} must be a number, got {value!r}")
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise ConfigError(f"{name} must be a number, got {value!r}") from None
    if not math.isfinite(v):
        raise ConfigError(f"{name} must be finite, got {value!r}")
    return v


def _range(name: str, text: str) -> list[float]:
    """``A:B:N`` (N values from A to B) or ``A:B:N:log`` (geometric)."""
    parts = text.split(":")
    log = len(parts) == 4 and parts[3] == "log"
    if len(parts) not in (3, 4) or (len(parts) == 4 and not log):
        raise ConfigError(f"{name}: a range is START:STOP:COUNT or START:STOP:COUNT:log, got {text!r}")
    a, b = _float(name, parts[0]), _float(name, parts[1])
    try:
        n = int(parts[2])
    except ValueError:
        raise ConfigError(f"{name}: the count of range {text!r} must be an integer") from None
    if n < 1:
        raise ConfigError(f"{name}: the count of range {text!r} must be >= 1")
    if log:
        if a <= 0 or b <= 0:
            raise ConfigError(f"{name}: a log range needs START and STOP > 0, got {text!r}")
        return [float(x) for x in np.geomspace(a, b, n)]
    return [float(x) for x in np.linspace(a, b, n)]


def _value(name: str, value: Any) -> Any:
    """One value of a parameter, converted to its kind (``None`` and ``"default"``: unset)."""
    if value is None or (isinstance(value, str) and value.strip().lower() in ("default", "none", "")):
        return None
    kind = PARAMS[name].kind
    if kind == "float":
        return _float(name, value)
    if kind == "vector":
        items = value.replace(",", " ").split() if isinstance(value, str) else value
        if not isinstance(items, Sequence) or not items:
            raise ConfigError(f"{name} must be a list of numbers, got {value!r}")
        return [_float(name, x) for x in items]
    if not isinstance(value, str):
        raise ConfigError(f"{name} must be a name, got {value!r}")
    return value.strip()


def axis_values(name: str, values: Any) -> tuple[Any, ...]:
    """The values of one axis, from a file or the command line.

    Args:
        name: A parameter of :data:`PARAMS`.
        values: A list, one value, or text: comma-separated values, ranges ``A:B:N`` /
            ``A:B:N:log`` for numbers; for ``q0`` vectors separated by ``;`` (entries by ``,``).
    """
    _check_name(name)
    kind = PARAMS[name].kind
    if isinstance(values, np.ndarray):
        values = values.tolist()
    if isinstance(values, str):
        sep = ";" if kind == "vector" else ","
        parts = [p.strip() for p in values.split(sep)]
        items: list[Any] = [p for p in parts if p] or [""]
    elif kind == "vector" and isinstance(values, Sequence) and values and not isinstance(values[0], (list, tuple)):
        items = [values]  # one vector
    elif isinstance(values, Sequence):
        items = list(values)
    else:
        items = [values]
    if kind == "float":  # ranges also inside lists (TOML h = ["0.1:2.5:13"])
        items = [x for v in items for x in (_range(name, v) if isinstance(v, str) and ":" in v else [v])]
    if not items:
        raise ConfigError(f"axis {name} has no values")
    return tuple(_value(name, v) for v in items)


def parse_axis(text: str) -> tuple[str, tuple[Any, ...]]:
    """``NAME=V1,V2,...`` (the CLI's ``--param``) → (name, values)."""
    name, sep, values = text.partition("=")
    if not sep:
        raise ConfigError(f"--param wants NAME=V1,V2,..., got {text!r}")
    return _check_name(name.strip()), axis_values(name.strip(), values)


# -- points ------------------------------------------------------------------------------------


def _gainless(solver: str) -> bool:
    from zdpin.solvers import solver_class

    return not solver_class(solver).traits.has_gain


def resolve(raw: Mapping[str, Any]) -> list[Point]:
    """The complete points of one element of a product: defaults, scenario runs, checks.

    Raises:
        UnknownNameError: an unknown parameter, solver, path kind or scenario.
        ConfigError: a value out of range, or a scenario with the robot or path given too.
    """
    from zdpin.control import RunOptions
    from zdpin.paths import PATH_KINDS
    from zdpin.scenarios import get_scenario

    given = {_check_name(k): v for k, v in raw.items() if v is not None}
    bases: list[dict[str, Any]] = [given]
    if "scenario" in given:
        clash = [k for k in _SCENARIO_SETS if k in given]
        if clash:
            raise ConfigError(
                f"scenario {given['scenario']} sets the robot, q0 and path; do not give {', '.join(clash)} with it"
            )
        sc = get_scenario(str(given["scenario"]))
        runs = [(r.solver, r.tau, r.h) for r in sc.runs]
        if "solver" in given:
            runs = [r for r in runs if r[0] == given["solver"]] or [(given["solver"], runs[0][1], runs[0][2])]
        fixed = {
            "scenario": sc.name,
            "robot": sc.robot,
            "q0": list(sc.q0),
            "path": "square",
            "size": sc.side,
            "period": sc.period,
            "duration": sc.duration,
            "kappa": sc.kappa,
        }
        bases = []
        for solver, tau, h in runs:
            own = {"solver": solver, "tau": tau, "h": None if "gamma" in given else h}
            bases.append({**fixed, **own, **{k: v for k, v in given.items() if k != "scenario"}})
    points = []
    for base in bases:
        p = {name: base.get(name, spec.default) for name, spec in PARAMS.items()}
        if p["h"] is not None and p["gamma"] is not None:
            raise ConfigError(f"give h or gamma, not both: got h={p['h']!r}, gamma={p['gamma']!r}")
        if _gainless(p["solver"]):
            p["h"] = p["gamma"] = None
        for name in ("h", "gamma", "size", "period"):
            if p[name] is not None and not p[name] > 0:
                raise ConfigError(f"{name} must be > 0, got {p[name]!r}")
        if p["path"] not in PATH_KINDS:
            raise UnknownNameError(f"unknown path {p['path']!r}; choose one of: {', '.join(PATH_KINDS)}")
        if p["on_singular"] not in _POLICIES:
            raise ConfigError(f"on_singular must be one of {', '.join(_POLICIES)}, got {p['on_singular']!r}")
        RunOptions(tau=p["tau"], duration=p["duration"], kappa=p["kappa"], on_singular=p["on_singular"])
        points.append(p)
    return points


def point_key(point: Mapping[str, Any]) -> str:
    """A stable key of a point: a hash of its set parameters, sorted (unset ones left out)."""
    items = {k: point[k] for k in sorted(point) if k in PARAMS and point[k] is not None}
    text = json.dumps(items, sort_keys=True, separators=(",", ":"))
    return hashlib.sha1(text.encode()).hexdigest()[:16]


# -- grids -------------------------------------------------------------------------------------


@dataclass(frozen=True)
class Grid:
    """A sweep grid: the union of Cartesian products of axes.

    Attributes:
        products: Each a mapping parameter → tuple of values.
        record: Which points get a Rerun recording: ``False``, ``True`` (all), or a tuple of
            mappings parameter → values (a point matching any of them).
    """

    products: tuple[Mapping[str, tuple[Any, ...]], ...]
    record: bool | tuple[Mapping[str, tuple[Any, ...]], ...] = False

    @classmethod
    def of(cls, axes: Mapping[str, Any] | Sequence[Mapping[str, Any]], record: Any = False) -> Grid:
        """A grid from one mapping of axes or a list of them (values: a list or one value)."""
        products = [axes] if isinstance(axes, Mapping) else list(axes)
        if not products:
            raise ConfigError("a grid needs at least one product of axes")
        made = tuple({_check_name(k): axis_values(k, v) for k, v in prod.items()} for prod in products)
        return cls(made, _record_spec(record))

    def points(self) -> list[Point]:
        """Every point of the grid, in order, each once."""
        seen: dict[str, Point] = {}
        for prod in self.products:
            names = list(prod)
            for combo in itertools.product(*(prod[n] for n in names)):
                for p in resolve(dict(zip(names, combo, strict=True))):
                    seen.setdefault(point_key(p), p)
        return list(seen.values())

    def records(self, point: Mapping[str, Any]) -> bool:
        """Whether ``point`` gets a recording."""
        if isinstance(self.record, bool):
            return self.record
        return any(all(_matches(point.get(k), vals) for k, vals in spec.items()) for spec in self.record)

    def with_axes(self, axes: Mapping[str, tuple[Any, ...]]) -> Grid:
        """The grid with ``axes`` set in every product (replacing those of the same name)."""
        return Grid(tuple({**prod, **axes} for prod in self.products), self.record)


def _matches(value: Any, wanted: Iterable[Any]) -> bool:
    for w in wanted:
        if isinstance(w, float) and isinstance(value, float):
            if math.isclose(w, value, rel_tol=1e-12):
                return True
        elif w == value:
            return True
    return False


def _record_spec(record: Any) -> bool | tuple[Mapping[str, tuple[Any, ...]], ...]:
    if isinstance(record, bool):
        return record
    if isinstance(record, str):
        if record.strip().lower() in ("all", "true"):
            return True
        name, values = parse_axis(record)
        return ({name: values},)
    specs = [record] if isinstance(record, Mapping) else list(record)
    return tuple({_check_name(k): axis_values(k, v) for k, v in spec.items()} for spec in specs)


def load_grid(path: str | os.PathLike[str]) -> Grid:
    """A grid from a TOML or JSON file.

    The file's keys are axes (a list of values or one value); ``record`` (``true``, or a table /
    list of tables of parameter values) chooses the points that get a recording; a list
    ``grid`` of tables (TOML ``[[grid]]``) makes a union of products, each completed by the
    top-level axes. Example::

        solver = ["newton", "edtzd-k", "tdtzd-u"]
        tau = [1e-2, 5e-3, 2e-3, 1e-3]
        path = "circle"
        size = 0.2
        duration = 2.0
        record = { solver = ["tdtzd-u"], tau = [1e-3] }
    """
    p = Path(path)
    try:
        text = p.read_text(encoding="utf-8")
    except OSError as exc:
        raise ConfigError(f"cannot read grid file {p}: {exc.strerror or exc}") from exc
    if p.suffix.lower() == ".json":
        try:
            data = json.loads(text)
        except json.JSONDecodeError as exc:
            raise ConfigError(f"grid file {p} is not valid JSON: {exc}") from None
    elif p.suffix.lower() == ".toml":
        data = _toml(p, text)
    else:
        raise ConfigError(f"grid file {p}: unknown format {p.suffix!r}; use .toml or .json")
    if not isinstance(data, Mapping):
        raise ConfigError(f"grid file {p} must hold a table of axes, got {type(data).__name__}")
    data = dict(data)
    record = data.pop("record", False)
    products = data.pop("grid", None)
    if products is None:
        return Grid.of(data, record)
    if not isinstance(products, list) or not all(isinstance(x, Mapping) for x in products):
        raise ConfigError(f"grid file {p}: 'grid' must be a list of tables of axes")
    return Grid.of([{**data, **prod} for prod in products], record)


def _toml(path: Path, text: str) -> Any:
    try:
        import tomllib
    except ModuleNotFoundError:  # Python 3.10
        try:
            import tomli as tomllib
        except ModuleNotFoundError:
            raise ConfigError(f"reading {path} needs Python >= 3.11 or the tomli package; or use JSON") from None
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"grid file {path} is not valid TOML: {exc}") from None
