"""URDF and SRDF reading into Pinocchio models, with readable errors; frame lookup, configuration checks.

A URDF is read once (:func:`read_urdf`): the bytes are parsed by one linear-time XML parse, checked in
URDF terms (every error one line naming the element), and the same text goes to Pinocchio
(``buildModelFromXML`` with mimic joints). The parsed :class:`UrdfText` is what the tool-frame choice,
the mesh resolver and ``zdpin inspect`` read: nothing parses the file a second time.
"""

from __future__ import annotations

import contextlib
import math
import os
import tempfile
import xml.etree.ElementTree as ET
from collections.abc import Iterator, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pinocchio as pin

from zdpin.errors import ConfigError, RobotFileError, RobotModelError
from zdpin.robot.catalog import KnownRobot

JOINT_TYPES = ("revolute", "continuous", "prismatic", "fixed", "floating", "planar")
MOVING_TYPES = ("revolute", "continuous", "prismatic")


@dataclass(frozen=True)
class UrdfJoint:
    """One ``<joint>`` of a URDF, as written.

    Attributes:
        name: Joint name.
        type: ``revolute``, ``continuous``, ``prismatic``, ``fixed``, ``floating`` or ``planar``.
        parent: Parent link name; ``child`` the child link name.
        lower: Lower limit [rad or m] (``None``: none given, e.g. continuous joints); ``upper`` likewise.
        mimic: ``(leader, multiplier, offset)`` for a joint that follows another, else ``None``.
    """

    name: str
    type: str
    parent: str
    child: str
    lower: float | None = None
    upper: float | None = None
    mimic: tuple[str, float, float] | None = None

    @property
    def moves(self) -> bool:
        """A revolute, continuous or prismatic joint (mimic followers included)."""
        return self.type in MOVING_TYPES


@dataclass(frozen=True)
class MeshRef:
    """A ``<mesh filename=...>`` of a link: the URI as written, the link, ``visual`` or ``collision``."""

    uri: str
    link: str
    kind: str


@dataclass(frozen=True)
class UrdfText:
    """A URDF read and checked once: its text, links, joints and mesh references.

    Attributes:
        path: The file it came from (for a xacro file: that file).
        text: The URDF XML (expanded, for xacro) that Pinocchio builds from.
        name: The ``<robot name>``.
        links: Link names in file order; ``root`` the one link no joint has as child.
        joints: The joints in file order.
        meshes: Every mesh reference, visual and collision.
    """

    path: Path
    text: str
    name: str
    links: tuple[str, ...]
    joints: tuple[UrdfJoint, ...]
    meshes: tuple[MeshRef, ...]
    root: str

    @property
    def file_name(self) -> str:
        return self.path.name

    def joint(self, name: str) -> UrdfJoint:
        """The joint called ``name`` (KeyError if none)."""
        for j in self.joints:
            if j.name == name:
                return j
        raise KeyError(name)

    def followers(self, leader: str) -> list[str]:
        """Names of the joints that mimic ``leader``."""
        return [j.name for j in self.joints if j.mimic is not None and j.mimic[0] == leader]


@contextlib.contextmanager
def _captured_stderr() -> Iterator[list[str]]:
    """Capture what C++ code writes to file descriptor 2 (urdfdom reports its errors there)."""
    out: list[str] = []
    try:
        saved = os.dup(2)
    except OSError:  # no real stderr (some notebook kernels): nothing to capture
        yield out
        return
    with tempfile.TemporaryFile(mode="w+b") as tmp:
        os.dup2(tmp.fileno(), 2)
        try:
            yield out
        finally:
            os.dup2(saved, 2)
            os.close(saved)
            tmp.seek(0)
            out.append(tmp.read().decode("utf-8", "replace").strip())


def _numbers(text: str | None, n: int, default: float, where: str) -> tuple[float, ...]:
    """``n`` finite numbers from an attribute such as ``xyz="0 0 1"`` (absent: ``default``s)."""
    if text is None:
        return (default,) * n
    parts = text.split()
    try:
        values = tuple(float(p) for p in parts)
    except ValueError:
        raise RobotFileError(f"{where} must be {n} numbers, got {text!r}") from None
    if len(values) != n or not all(math.isfinite(v) for v in values):
        raise RobotFileError(f"{where} must be {n} finite numbers, got {text!r}")
    return values


def _number(text: str | None, where: str) -> float | None:
    if text is None:
        return None
    try:
        v = float(text)
    except ValueError:
        raise RobotFileError(f"{where} must be a number, got {text!r}") from None
    if not math.isfinite(v):
        raise RobotFileError(f"{where} must be a finite number, got {text!r}")
    return v


def parse_urdf_text(data: bytes | str, path: Path) -> UrdfText:
    """Parse and check URDF XML; every problem is one :class:`RobotFileError` line naming the element.

    Args:
        data: The XML.
        path: The file it came from (named in messages, and the folder of relative mesh paths).

    Raises:
        RobotFileError: empty, malformed, not a URDF, or a URDF urdfdom would refuse (no link,
            duplicate names, unknown joint types, missing or undefined links, NaN origins, several
            roots, a kinematic loop, a mimic of an unknown joint).
    """
    raw = data.encode("utf-8") if isinstance(data, str) else data
    name = path.name
    if not raw.strip():
        raise RobotFileError(f"URDF file is empty: {path}")
    if b"<!ENTITY" in raw:  # entity expansion can make a small file take unbounded time and memory
        raise RobotFileError(f"{name} declares XML entities (<!ENTITY>); URDF files do not use them")
    try:
        root = ET.fromstring(raw)  # one linear pass (ET.parse on a file is quadratic on huge comments)
    except (ET.ParseError, LookupError, ValueError) as exc:  # LookupError: an unknown declared encoding
        raise RobotFileError(f"malformed URDF XML in {path}: {exc}") from exc
    if root.tag != "robot":
        raise RobotFileError(f"{path} is not a URDF: its root element is <{root.tag}>, expected <robot>")
    links: list[str] = []
    meshes: list[MeshRef] = []
    for el in root.findall("link"):
        lname = el.get("name")
        if not lname:
            raise RobotFileError(f"{name}: a <link> has no name attribute")
        if lname in links:
            raise RobotFileError(f"{name} defines link {lname!r} twice: link names must be unique")
        links.append(lname)
        for kind in ("visual", "collision"):
            for part in el.findall(kind):
                _numbers(_origin(part, "xyz"), 3, 0.0, f"{name}: <{kind}> <origin xyz> of link {lname!r}")
                _numbers(_origin(part, "rpy"), 3, 0.0, f"{name}: <{kind}> <origin rpy> of link {lname!r}")
                for mesh in part.iter("mesh"):
                    uri = mesh.get("filename")
                    if not uri:
                        raise RobotFileError(f"{name}: a <mesh> of link {lname!r} has no filename")
                    meshes.append(MeshRef(uri, lname, kind))
    if not links:
        raise RobotFileError(f"{name} defines no <link>: a URDF needs at least one link")
    rewrite = False
    if "world" not in links and any(
        (p := j.find("parent")) is not None and p.get("link") == "world" for j in root.findall("joint")
    ):  # Gazebo and Drake files attach the root to an implicit "world" link
        root.insert(0, ET.Element("link", {"name": "world"}))
        links.insert(0, "world")
        rewrite = True
    joints = [_parse_joint(el, name, links) for el in root.findall("joint")]
    _check_tree(joints, links, name)
    children = {j.child for j in joints}
    root_link = next(lk for lk in links if lk not in children)
    if not root.get("name"):  # urdfdom refuses a nameless <robot> (xacro output often is): name it after the file
        root.set("name", path.name.split(".")[0])
        rewrite = True
    if rewrite:
        text = ET.tostring(root, encoding="unicode")
    else:
        text = raw.decode("utf-8", "replace") if isinstance(data, bytes) else data
    return UrdfText(path, text, str(root.get("name")), tuple(links), tuple(joints), tuple(meshes), root_link)


def _origin(el: ET.Element, attr: str) -> str | None:
    o = el.find("origin")
    return None if o is None else o.get(attr)


def _parse_joint(el: ET.Element, name: str, links: Sequence[str]) -> UrdfJoint:
    jname = el.get("name")
    if not jname:
        raise RobotFileError(f"{name}: a <joint> has no name attribute")
    where = f"{name}: joint {jname!r}"
    kind = el.get("type")
    if kind not in JOINT_TYPES:
        raise RobotFileError(f"{where} has type {kind!r}; URDF joint types are: {', '.join(JOINT_TYPES)}")
    ends = []
    for tag in ("parent", "child"):
        sub = el.find(tag)
        link = None if sub is None else sub.get("link")
        if not link:
            raise RobotFileError(f"{where} has no <{tag} link=...>")
        if link not in links:
            raise RobotFileError(f"{where} names {tag} link {link!r}, which the URDF does not define")
        ends.append(link)
    _numbers(_origin(el, "xyz"), 3, 0.0, f"{where} <origin xyz>")
    _numbers(_origin(el, "rpy"), 3, 0.0, f"{where} <origin rpy>")
    axis_el = el.find("axis")
    axis = _numbers(None if axis_el is None else axis_el.get("xyz"), 3, 0.0, f"{where} <axis xyz>")
    if axis_el is not None and kind in MOVING_TYPES and not any(axis):
        raise RobotFileError(f"{where} has a zero <axis xyz>: give the direction it turns or slides along")
    lower = upper = None
    lim = el.find("limit")
    if kind in ("revolute", "prismatic"):
        if lim is None:
            raise RobotFileError(f"{where} is {kind} but has no <limit lower upper effort velocity>")
        for attr in ("effort", "velocity"):
            if lim.get(attr) is None:
                raise RobotFileError(f"{where} <limit> has no {attr} attribute (urdfdom needs it)")
        lower = _number(lim.get("lower", "0"), f"{where} <limit lower>")
        upper = _number(lim.get("upper", "0"), f"{where} <limit upper>")
    elif lim is not None:
        _number(lim.get("velocity"), f"{where} <limit velocity>")
    mimic = None
    mim = el.find("mimic")
    if mim is not None and kind in MOVING_TYPES:
        leader = mim.get("joint")
        if not leader:
            raise RobotFileError(f"{where} <mimic> names no joint")
        mult = _number(mim.get("multiplier", "1"), f"{where} <mimic multiplier>")
        off = _number(mim.get("offset", "0"), f"{where} <mimic offset>")
        mimic = (leader, float(mult or 0.0), float(off or 0.0))
    return UrdfJoint(jname, kind, ends[0], ends[1], lower, upper, mimic)


def _check_tree(joints: Sequence[UrdfJoint], links: Sequence[str], name: str) -> None:
    """One root, one parent per link, no cycle, unique joint names, mimics of existing joints."""
    seen: dict[str, UrdfJoint] = {}
    parent_of: dict[str, UrdfJoint] = {}
    for j in joints:
        if j.name in seen:
            raise RobotFileError(f"{name} defines joint {j.name!r} twice: joint names must be unique")
        seen[j.name] = j
        if j.parent == j.child:
            raise RobotFileError(f"{name}: joint {j.name!r} connects link {j.child!r} to itself")
        if j.child in parent_of:
            other = parent_of[j.child]
            raise RobotFileError(
                f"{name} has a kinematic loop: link {j.child!r} is the child of joint {other.name!r} and of joint "
                f"{j.name!r}; a URDF must be a tree (zdpin cannot model closed chains: remove joint {j.name!r})"
            )
        parent_of[j.child] = j
    roots = [lk for lk in links if lk not in parent_of]
    if len(roots) > 1:
        shown = ", ".join(roots[:6]) + (f" and {len(roots) - 6} more" if len(roots) > 6 else "")
        raise RobotFileError(
            f"{name} has {len(roots)} root links ({shown}): every link but one must be the child of a joint"
        )
    if not roots:
        raise RobotFileError(f"{name} has a kinematic loop: every link is the child of a joint, so there is no root")
    reached = {roots[0]}
    children: dict[str, list[str]] = {}
    for j in joints:
        children.setdefault(j.parent, []).append(j.child)
    stack = [roots[0]]
    while stack:
        for c in children.get(stack.pop(), []):
            if c not in reached:
                reached.add(c)
                stack.append(c)
    if len(reached) < len(links):
        loop = next(j for j in joints if j.child not in reached)
        raise RobotFileError(
            f"{name} has a kinematic loop through joint {loop.name!r} (link {loop.child!r} is not connected to "
            f"the root {roots[0]!r}); a URDF must be a tree"
        )
    for j in joints:
        if j.mimic is None:
            continue
        leader = seen.get(j.mimic[0])
        if leader is None or not leader.moves:
            raise RobotFileError(f"{name}: joint {j.name!r} mimics {j.mimic[0]!r}, which is not a moving joint here")
        if leader.mimic is not None:
            raise RobotFileError(
                f"{name}: joint {j.name!r} mimics {leader.name!r}, which itself mimics {leader.mimic[0]!r}: "
                "mimic the first joint directly"
            )


def read_urdf(path: Path, xacro_args: Mapping[str, str] | None = None, package_dirs: Sequence[Path] = ()) -> UrdfText:
    """Read a URDF (or a ``.xacro`` file, expanded with the ``xacro`` extra) and check it.

    Raises:
        RobotFileError: missing, not a file, empty, malformed or invalid URDF; xacro problems.
    """
    if not path.exists():
        raise RobotFileError(f"URDF file not found: {path}")
    if not path.is_file():
        raise RobotFileError(f"URDF path is not a file: {path}")
    if path.suffix == ".xacro":
        from zdpin.robot.xacro import expand_xacro

        return parse_urdf_text(expand_xacro(path, xacro_args or {}, package_dirs), path)
    if xacro_args:
        raise ConfigError(f"--xacro-arg applies to .xacro files only; {path.name} is not one")
    return parse_urdf_text(path.read_bytes(), path)


def build_model(urdf: UrdfText) -> pin.Model:
    """The Pinocchio model of a checked URDF, mimic joints as followers (``mimic=True``).

    Raises:
        RobotFileError: what Pinocchio still refuses, in one line.
        RobotModelError: the URDF has no moving joint.
    """
    if not any(j.moves for j in urdf.joints):
        count = f"its {len(urdf.joints)} joints are all fixed" if urdf.joints else "it has no joint"
        raise RobotModelError(f"{urdf.file_name} has no moving joint ({count}): there is nothing to control")
    model, failure, err = _pin_build(urdf.text, mimic=True)
    if failure is not None and "mimic" in str(failure).lower():
        plain, plain_failure, _ = _pin_build(urdf.text, mimic=False)
        if plain_failure is None:
            import warnings

            from zdpin.errors import ZdpinWarning

            warnings.warn(
                f"{urdf.file_name}: Pinocchio cannot model its mimic joints ({str(failure).strip()[:120]}); "
                "they move as independent joints here",
                ZdpinWarning,
                stacklevel=3,
            )
            return plain
    if failure is not None:
        lines = [s for s in [*err, str(failure)] if s]
        detail = next((s for s in " ".join(lines).splitlines() if s.strip()), "")
        raise RobotFileError(f"cannot build a model from URDF {urdf.path}: {detail[:300]}") from failure
    return model


def _pin_build(text: str, mimic: bool) -> tuple[pin.Model, Exception | None, list[str]]:
    with _captured_stderr() as err:
        try:
            return pin.buildModelFromXML(text, mimic), None, err
        except (ValueError, RuntimeError) as exc:
            failure = exc
    return pin.Model(), failure, err


def _build_model(path: Path) -> pin.Model:
    """The model of the URDF at ``path`` (read and checked first)."""
    return build_model(read_urdf(path))


def reference_from_srdf(
    model: pin.Model, urdf: UrdfText, srdf: Path, state: str | None
) -> tuple[np.ndarray, str] | None:
    """The SRDF group state ``state`` (``None``: the first of default, home, ready, zero, else any) as a
    q of ``model``. The SRDF is read on the model without mimic joints (Pinocchio refuses states that
    name a follower), then copied joint by joint."""
    with _captured_stderr():
        try:
            plain = pin.buildModelFromXML(urdf.text)
            pin.loadReferenceConfigurations(plain, str(srdf), False)
        except (ValueError, RuntimeError):
            return None
    refs = plain.referenceConfigurations
    names = [str(e.key()) for e in refs]
    if state is None:
        state = next((s for s in ("default", "home", "ready", "zero") if s in names), names[0] if names else None)
    if state not in names:
        return None
    q_plain = np.array(refs[state])
    q = np.asarray(pin.neutral(model))
    for j in range(1, model.njoints):
        joint = model.joints[j]
        if joint.shortname() == "JointModelMimic" or not plain.existJointName(model.names[j]):
            continue
        src = plain.joints[plain.getJointId(model.names[j])]
        q[joint.idx_q : joint.idx_q + joint.nq] = q_plain[src.idx_q : src.idx_q + src.nq]
    return q, state


def frame_id_of(model: pin.Model, name: str) -> int:
    """Index of the frame called ``name``; a body frame wins where a joint frame shares its name."""
    matches = [i for i, f in enumerate(model.frames) if f.name == name]
    order = [pin.FrameType.BODY, pin.FrameType.OP_FRAME, pin.FrameType.FIXED_JOINT, pin.FrameType.JOINT]
    return min(matches, key=lambda i: order.index(model.frames[i].type) if model.frames[i].type in order else 9)


def fill_reference(full: pin.Model, q_full: np.ndarray, entry: KnownRobot) -> None:
    """Write a known robot's reference (of the joints it does not lock by default) into q_full."""
    values = np.array(entry.q_reference, dtype=float)
    i = 0
    for j in range(1, full.njoints):
        if full.names[j] in entry.lock:
            continue
        joint = full.joints[j]
        q_full[joint.idx_q : joint.idx_q + joint.nq] = values[i : i + joint.nq]
        i += joint.nq
    if i != values.size:
        raise ConfigError(f"reference of {entry.urdf} has {values.size} values, expected {i}")


def parse_q(values: Sequence[float] | np.ndarray, size: int, what: str) -> np.ndarray:
    """``values`` as a float vector of ``size`` finite entries, or a ConfigError naming ``what``."""
    try:
        q = np.asarray(values, dtype=float).reshape(-1)
    except (TypeError, ValueError):
        raise ConfigError(f"{what} must be an array of {size} numbers, got {values!r}") from None
    if q.shape != (size,):
        raise ConfigError(f"{what} must have {size} values, got {q.size}")
    if not np.all(np.isfinite(q)):
        raise ConfigError(f"{what} must be finite, got {q.tolist()}")
    return q
