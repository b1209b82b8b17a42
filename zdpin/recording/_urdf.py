"""The robot in a recording: a URDF copy with only verified meshes, and each joint's parent→child
transform (mimic followers included) for the animated robot.

What a recording may contain: the visual meshes of the URDF that resolve (one resolver,
:class:`~zdpin.robot.meshes.MeshResolver`) to files that are meshes by extension and by content
(:func:`~zdpin.robot.meshes.is_mesh_file`). Anything else a URDF names (``file:///etc/passwd``, a text
file called ``.stl``, textures) is left out, with one warning naming it; collision geometry is never
recorded.
"""

from __future__ import annotations

import hashlib
import math
import re
import struct
import tempfile
import warnings
import xml.etree.ElementTree as ET
from collections import OrderedDict
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
import rerun as rr

from zdpin.errors import ZdpinWarning
from zdpin.recording._cachefiles import CHUNKS, mark_used, prune, read_chunks, write_chunks
from zdpin.recording._common import Array
from zdpin.recording._layouts import forget_layouts
from zdpin.recording._meshes import FORMAT as MESH_FORMAT
from zdpin.recording._meshes import (
    Triangles,
    collada_triangles,
    converted,
    forget_cache_names,
    mesh3d,
    mesh_cache_dir,
)
from zdpin.robot.meshes import is_mesh_file

if TYPE_CHECKING:
    from zdpin.robot import Robot


def _quat_rpy(rpy: Sequence[float]) -> Array:
    """Quaternion (x, y, z, w) of the URDF rotation Rz(yaw) Ry(pitch) Rx(roll)."""
    r, p, y = (0.5 * float(a) for a in rpy)
    cr, sr, cp, sp, cy, sy = (
        math.cos(r),
        math.sin(r),
        math.cos(p),
        math.sin(p),
        math.cos(y),
        math.sin(y),
    )
    return np.array(
        [
            sr * cp * cy - cr * sp * sy,
            cr * sp * cy + sr * cp * sy,
            cr * cp * sy - sr * sp * cy,
            cr * cp * cy + sr * sp * sy,
        ]
    )


def _quat_mul(a: Array, b: Array) -> Array:
    """Hamilton product a ⊗ b of quaternions (x, y, z, w) along the last axis, broadcast."""
    ax, ay, az, aw = np.moveaxis(np.asarray(a), -1, 0)
    bx, by, bz, bw = np.moveaxis(np.asarray(b), -1, 0)
    return np.stack(
        [
            aw * bx + ax * bw + ay * bz - az * by,
            aw * by - ax * bz + ay * bw + az * bx,
            aw * bz + ax * by - ay * bx + az * bw,
            aw * bw - ax * bx - ay * by - az * bz,
        ],
        axis=-1,
    )


def _rotate(q: Array, v: Array) -> Array:
    """Rotate the vector v (3,) by the unit quaternion q (x, y, z, w)."""
    u, w = q[:3], q[3]
    return np.asarray(v + 2.0 * np.cross(u, np.cross(u, v) + w * v))


@dataclass
class _Joint:
    """A URDF joint's parent→child transform as a function of its value."""

    name: str
    kind: str  # revolute, continuous, prismatic, fixed, ...
    parent: str  # prefixed frame names
    child: str
    xyz: Array
    quat: Array  # of the origin rotation
    axis: Array
    scale: float = 1.0  # a mimic follower's value is scale · (its column) + offset
    offset: float = 0.0
    entity: str = ""  # the entity of an animated joint's transform

    @property
    def moves(self) -> bool:
        return self.kind in ("revolute", "continuous", "prismatic")

    def transforms(self, values: Array) -> tuple[Array, Array]:
        """Translations (n, 3) and quaternions (n, 4; xyzw) at the joint values [rad or m]."""
        t, q = JointSet([self]).transforms(np.asarray(values, dtype=float).reshape(-1, 1))
        return t[:, 0], q[:, 0]


class JointSet:
    """Several joints' parent→child transforms at once, for a block of joint values.

    A revolute joint at angle θ turns by q_o ⊗ (sin(θ/2) u, cos(θ/2)) = cos(θ/2) A + sin(θ/2) B,
    with q_o its origin rotation, u its axis, A = q_o and B = q_o ⊗ (u, 0); a prismatic joint at
    d moves its child by d R_o u.
    """

    def __init__(self, joints: Sequence[_Joint]) -> None:
        self.joints = list(joints)
        J = len(self.joints)
        self.scale = np.array([j.scale for j in joints], dtype=float)
        self.offset = np.array([j.offset for j in joints], dtype=float)
        self.affine = bool(np.any(self.scale != 1.0) or np.any(self.offset != 0.0))
        self.xyz = np.array([j.xyz for j in joints]).reshape(J, 3)
        self.A = np.array([j.quat for j in joints]).reshape(J, 4)
        self.B = np.zeros((J, 4))
        self.slide = np.zeros((J, 3))
        self.revolute = np.zeros(J, dtype=bool)
        for i, j in enumerate(joints):
            if j.kind in ("revolute", "continuous"):
                self.B[i] = _quat_mul(j.quat, np.append(j.axis, 0.0))
                self.revolute[i] = True
            elif j.kind == "prismatic":
                self.slide[i] = _rotate(j.quat, j.axis)
        self.turns = bool(self.revolute.any())
        self.slides = bool(self.slide.any())

    def transforms(self, values: Array) -> tuple[Array, Array]:
        """Translations (n, J, 3) and quaternions (n, J, 4; xyzw) at the values (n, J)."""
        n, J = values.shape
        if self.affine:
            values = values * self.scale + self.offset
        t = np.broadcast_to(self.xyz, (n, J, 3))
        if self.slides:
            t = t + values[:, :, None] * self.slide
        if not self.turns:
            return t, np.broadcast_to(self.A, (n, J, 4))
        half = 0.5 * values[:, :, None]
        if not self.revolute.all():
            half = np.where(self.revolute[:, None], half, 0.0)  # other joints keep q_o
        return t, np.cos(half) * self.A + np.sin(half) * self.B


def joint_specs(tree: rr.urdf.UrdfTree) -> list[dict[str, Any]]:
    """The joints of Rerun's reading of a URDF as JSON values (what :func:`_urdf_joints` needs; a
    robot file keeps them, so that a later process need not parse the URDF again)."""
    return [
        {
            "name": j.name,
            "kind": j.joint_type,
            "parent": j.parent_link,
            "child": j.child_link,
            "xyz": [float(v) for v in j.origin_xyz],
            "rpy": [float(v) for v in j.origin_rpy],
            "axis": [float(v) for v in j.axis],
        }
        for j in tree.joints()
    ]


def _urdf_joints(specs: Sequence[Mapping[str, Any]], frame_prefix: str) -> list[_Joint]:
    joints = []
    for j in specs:
        axis = np.array(j["axis"], dtype=float)
        norm = float(np.linalg.norm(axis))
        joints.append(
            _Joint(
                name=str(j["name"]),
                kind=str(j["kind"]),
                parent=frame_prefix + str(j["parent"]),
                child=frame_prefix + str(j["child"]),
                xyz=np.array(j["xyz"], dtype=float),
                quat=_quat_rpy(j["rpy"]),
                axis=axis / norm if norm > 0 else np.array([1.0, 0.0, 0.0]),
            )
        )
    return joints


#: Files already checked by is_mesh_file, by (path, size, modification time): a verdict holds while
#: the file is unchanged (parsing the Panda's COLLADA meshes costs tens of ms, every run otherwise).
_MESH_CHECKED: dict[tuple[str, int, int], bool] = {}


def _mesh_key(path: Path) -> tuple[str, int, int] | None:
    """The (path, size, modification time) of a file :func:`~zdpin.robot.meshes.is_mesh_file` accepts
    (or a COLLADA file converted before), None for any other; the verdict is remembered while the
    file is unchanged."""
    try:
        st = path.stat()
    except OSError:
        return None
    key = (str(path), st.st_size, st.st_mtime_ns)
    verdict = _MESH_CHECKED.get(key)
    if verdict is None:
        verdict = _MESH_CHECKED[key] = converted(path) or is_mesh_file(path)
    return key if verdict else None


def _recordable_urdf(robot: Robot) -> tuple[str, tuple[tuple[str, int, int], ...]]:
    """A copy of the robot's URDF for Rerun to read (module docstring): each visual mesh replaced by the
    absolute path of the verified mesh file it resolves to, every other file reference removed.

    Returns its text and the (path, size, modification time) of each mesh it names. Warns once,
    naming the files left out because they are not meshes.
    """
    assert robot.urdf is not None
    root = ET.fromstring(robot.urdf.text)
    skipped: list[str] = []
    meshes: list[tuple[str, int, int]] = []
    for link in root.findall("link"):
        for collision in link.findall("collision"):
            link.remove(collision)
        for visual in link.findall("visual"):
            for mesh in visual.iter("mesh"):
                uri = mesh.get("filename", "")
                found = robot.resolve_uri(uri)
                key = _mesh_key(found) if found is not None else None
                if key is not None:
                    mesh.set("filename", str(found))
                    meshes.append(key)
                else:
                    if found is not None and uri not in skipped:
                        skipped.append(uri if str(found) in uri else f"{uri} ({found})")
                    link.remove(visual)  # missing meshes were reported when the robot was loaded
                    break
    for parent in root.iter():
        for texture in parent.findall("texture"):
            parent.remove(texture)
    if skipped:
        warnings.warn(
            f"the recording leaves out {len(skipped)} file(s) the URDF names that are not meshes: {', '.join(skipped)}",
            ZdpinWarning,
            stacklevel=4,
        )
    return ET.tostring(root, encoding="unicode"), tuple(meshes)


@dataclass
class _Loaded:
    """A recordable URDF as Rerun read it: its root link and joints (:func:`joint_specs`), the chunks
    of its visuals, the frame each visual is attached to, and the COLLADA visuals converted to
    triangles (by entity path, each a static ``Mesh3D`` chunk; see :mod:`._meshes`).

    Read without a frame prefix, ``frames`` holds the frame names for :func:`log_robot` to prefix per
    run, so one read serves every run of the arm. Where Rerun wrote a frame name elsewhere than in a
    chunk of its own (``rewritable`` false), the URDF is read again under each run's prefix instead.
    """

    root: str
    joints: list[dict[str, Any]]
    visuals: list[rr.chunk.Chunk]
    meshes: list[tuple[str, rr.chunk.Chunk]]
    frames: list[tuple[str, str]]
    rewritable: bool = True


def _static_chunk(entity: str, archetype: rr.AsComponents) -> rr.chunk.Chunk:
    """One static row of ``archetype`` as a chunk, sent as it is with the visuals' chunks rather than
    ``log``-ged through Rerun's batcher."""
    columns = [
        rr.ComponentColumn(b.component_descriptor(), b, offsets=np.array([0, len(b.as_arrow_array())], np.int32))
        for b in archetype.as_component_batches()
    ]
    return rr.chunk.Chunk.from_columns(entity, [], columns)


_FRAME = "CoordinateFrame:frame"
_MESH = "Mesh3D:vertex_positions"


def _components(batch: Any) -> list[str]:
    """The component columns of a chunk's record batch (Rerun's row ids left out)."""
    return [n for n in batch.schema.names if not n.startswith("rerun.controls.")]


def _frame_only(batch: Any) -> str | None:
    """The frame name of a one-row chunk (its record batch) that holds nothing but a ``CoordinateFrame``
    (else None)."""
    if _components(batch) != [_FRAME] or batch.num_rows != 1:
        return None
    names = batch.column(_FRAME)[0].as_py()
    return names[0] if isinstance(names, list) and len(names) == 1 and isinstance(names[0], str) else None


#: The last robots read, by (URDF copy, its meshes' files, frame prefix; the prefix is "" unless the
#: frames are not rewritable): the next run of the same arm sends the same chunks again (relocated,
#: so with new chunk ids) instead of reading and parsing every mesh file again. A few entries: a
#: chunk list holds the meshes' bytes.
_LOADED: OrderedDict[tuple[str, tuple[tuple[str, int, int], ...], str], _Loaded] = OrderedDict()
_LOADED_MAX = 2


def clear_caches() -> None:
    """Forget the robots read, the mesh files checked and the layouts kept: the next run reads and
    checks them again, as the first run of a new process does (from the mesh, robot and layout
    caches on disk, which stay)."""
    _LOADED.clear()
    _MESH_CHECKED.clear()
    forget_cache_names()
    forget_layouts()


def _load(robot: Robot, frame_prefix: str, progress: bool | None = False) -> _Loaded:
    """The robot as Rerun reads it, for a run whose frames take ``frame_prefix`` (see :class:`_Loaded`)."""
    text, meshes = _recordable_urdf(robot)
    loaded = _read(robot, text, meshes, "", progress)
    return loaded if loaded.rewritable else _read(robot, text, meshes, frame_prefix, progress)


def _read(
    robot: Robot, text: str, meshes: tuple[tuple[str, int, int], ...], frame_prefix: str, progress: bool | None
) -> _Loaded:
    key = (text, meshes, frame_prefix)
    loaded = _LOADED.get(key)
    if loaded is not None:
        _LOADED.move_to_end(key)
        return loaded
    loaded = None if frame_prefix else _from_file(robot, text, meshes)
    if loaded is None:
        loaded = _from_urdf(robot, text, meshes, frame_prefix, progress)
    _LOADED[key] = loaded
    while len(_LOADED) > _LOADED_MAX:
        _LOADED.popitem(last=False)
    return loaded


def _from_urdf(
    robot: Robot, text: str, meshes: tuple[tuple[str, int, int], ...], frame_prefix: str, progress: bool | None
) -> _Loaded:
    """Rerun's reading of the URDF copy, COLLADA visuals swapped for their triangles; kept in the
    robot cache (:func:`_robot_file`) when read without a prefix."""
    with tempfile.TemporaryDirectory(prefix="zdpin-urdf-") as tmp:
        copy, stand_ins = _stand_ins(text, Path(tmp), progress)
        tree = _tree(robot, copy, Path(tmp), frame_prefix or None)
        visuals = [  # collision geometry is left out; Rerun reads the meshes while streaming
            c for c in tree.stream(include_joint_transforms=False) if "/collision_geometries" not in c.entity_path
        ]
    chunks = []
    for chunk in visuals:
        tri = stand_ins.get(_blob(chunk.to_record_batch()) or b"") if stand_ins else None
        chunks.append(chunk if tri is None else _static_chunk(chunk.entity_path, mesh3d(tri)))
    root, joints = tree.root_link().name, joint_specs(tree)
    loaded = _classified(root, joints, chunks, [c.to_record_batch() for c in chunks], frame_prefix)
    colladas = sum(Path(m[0]).suffix.lower() == ".dae" for m in meshes)
    if not frame_prefix and loaded.rewritable and len(loaded.meshes) == colladas:
        # every COLLADA file converted: one that did not may convert in a later process (trimesh
        # installed, say), so its arm is not kept
        _write_robot_file(_robot_file(text, meshes), chunks, root, joints)
    return loaded


def _tree(robot: Robot, text: str, folder: Path, frame_prefix: str | None = None) -> rr.urdf.UrdfTree:
    """Rerun's tree of the URDF ``text``, written into ``folder`` under the robot's file name."""
    path = folder / (robot.urdf_path.name.split(".")[0] + ".urdf")
    path.write_text(text, encoding="utf-8")
    return rr.urdf.UrdfTree.from_file_path(path, frame_prefix=frame_prefix)


def _classified(
    root: str, joints: list[dict[str, Any]], chunks: list[rr.chunk.Chunk], batches: list[Any], frame_prefix: str
) -> _Loaded:
    """The visuals' chunks (and their record batches) sorted into triangles, frames (read without a
    prefix) and the rest."""
    kept: list[rr.chunk.Chunk] = []
    triangles: list[tuple[str, rr.chunk.Chunk]] = []
    frames: list[tuple[str, str]] = []
    rewritable = True
    for chunk, batch in zip(chunks, batches, strict=True):
        if _MESH in _components(batch):
            triangles.append((chunk.entity_path, chunk))
            continue
        frame = None if frame_prefix else _frame_only(batch)
        if frame is not None:
            frames.append((chunk.entity_path, frame))
            continue
        if not frame_prefix and any("frame" in n.lower() for n in _components(batch)):
            rewritable = False  # a frame name inside other data: only Rerun's loader can prefix it
        kept.append(chunk)
    return _Loaded(root, joints, kept, triangles, frames, rewritable)


#: Bumped when what a robot file holds changes: older files are then not read.
ROBOT_FORMAT = 2
#: Robot files kept (the most recently used): a URDF edited again and again makes a file each time.
ROBOT_FILES = 16


def _robot_file(text: str, meshes: tuple[tuple[str, int, int], ...]) -> Path:
    """The robot cache's file for a URDF copy and its meshes' files (path, size, modification time),
    for this Rerun version and this conversion of COLLADA files (:data:`._meshes.FORMAT`): beside the
    mesh cache, ``robots/<hash>.chunks`` (a file of chunks, :mod:`._cachefiles`)."""
    key = f"{ROBOT_FORMAT}|{MESH_FORMAT}|{rr.__version__}|{text}|{meshes!r}"
    return mesh_cache_dir().parent / "robots" / f"{hashlib.sha256(key.encode()).hexdigest()[:32]}{CHUNKS}"


def _write_robot_file(file: Path, chunks: list[rr.chunk.Chunk], root: str, joints: list[dict[str, Any]]) -> None:
    """Keep ``chunks``, the root link and the joints in ``file`` and its record (:mod:`._cachefiles`).

    A folder that cannot be written is left alone: the mesh cache beside it warns about it.
    """
    try:
        write_chunks(file, chunks, root=root, joints=joints)
    except Exception:  # a full disk or chunks Arrow cannot write: the next process reads the URDF
        return
    prune(file.parent, CHUNKS, ROBOT_FILES, former=".rrd")


def _from_file(robot: Robot, text: str, meshes: tuple[tuple[str, int, int], ...]) -> _Loaded | None:
    """The robot as a former reading left it in the robot cache; None if there is none, or it is not
    whole (its size or record is not the recorded one), or it cannot be read."""
    file = _robot_file(text, meshes)
    try:
        chunks, batches, record = read_chunks(file)
        loaded = _classified(str(record["root"]), list(record["joints"]), chunks, batches, "")
        _urdf_joints(loaded.joints, "")  # a record whose joints lack a field is not one
    except Exception:  # missing, damaged, of another format
        return None
    mark_used(file)
    return loaded if loaded.rewritable else None


def _stand_ins(text: str, folder: Path, progress: bool | None = False) -> tuple[str, dict[bytes, Triangles]]:
    """The URDF copy with each COLLADA visual that converts (:func:`collada_triangles`) pointing at a
    stand-in in ``folder``: a one-triangle STL whose bytes say which, so that Rerun places the visual
    (its link, origin and scale) without reading the COLLADA, and the chunk it makes of the stand-in's
    bytes is swapped for the triangles.

    Files not converted before show a progress bar once converting has taken a second (``progress``:
    as :attr:`~zdpin.control.RunOptions.progress`).
    """
    root = ET.fromstring(text)
    stand_ins: dict[bytes, Triangles] = {}
    meshes = list(root.iter("mesh"))  # the copy holds visuals only
    sources = [Path(m.get("filename", "")) for m in meshes]
    fresh = {f for f in sources if f.suffix.lower() == ".dae" and not converted(f)}  # what the bar counts
    bar = _conversion_bar(len(fresh), progress) if fresh else None
    for i, (mesh, source) in enumerate(zip(meshes, sources, strict=True)):
        tri = collada_triangles(source) if source.suffix.lower() == ".dae" else None
        if bar is not None and source in fresh:
            fresh.discard(source)  # a file two visuals share counts once
            bar.update(1)
        if tri is None:
            continue
        blob = f"zdpin stand-in {i} for {source.name}".encode()[:80].ljust(80) + struct.pack("<I", 1) + bytes(50)
        stand_in = folder / f"stand-in-{i}.stl"
        stand_in.write_bytes(blob)
        mesh.set("filename", str(stand_in))
        stand_ins[blob] = tri
    if bar is not None:
        bar.close()
    return (ET.tostring(root, encoding="unicode") if stand_ins else text), stand_ins


def _conversion_bar(total: int, progress: bool | None) -> Any:
    from tqdm.auto import tqdm

    disable = None if progress is None else not progress
    desc = "COLLADA meshes to triangles (once, kept in the mesh cache)"
    return tqdm(total=total, delay=1.0, unit="mesh", desc=desc, leave=False, disable=disable)


def _blob(batch: Any) -> bytes | None:
    """The bytes of a one-row ``Asset3D`` chunk, given its record batch (``None`` for any other chunk)."""
    if "Asset3D:blob" not in batch.schema.names or batch.num_rows != 1:
        return None
    # the row's blobs through scalars, not ListArray.flatten: that imports pyarrow.compute, ~55 ms of
    # CPU in a new process's first recording
    blobs = batch.column("Asset3D:blob")[0].values
    if blobs is None or len(blobs) != 1 or not blobs[0].is_valid:
        return None
    return bytes(np.asarray(blobs[0].values))


def log_robot(
    rec: rr.RecordingStream, robot: Robot, P: str, progress: bool | None = False
) -> tuple[JointSet, list[int]]:
    """Log the robot's visual meshes and static joint transforms under the run prefix ``P``.

    Each animated joint gets its own entity ``P/robot/joints/<joint>`` (the recorder sends its
    transforms). ``progress``: a bar while COLLADA files are converted the first time (see
    :func:`_stand_ins`).

    Returns the animated joints (moving joints of the robot and their mimic followers) and, for each,
    its column in :meth:`Robot.angles` (a follower uses its leader's, scaled and offset).
    """
    loaded = _load(robot, f"{P}/", progress)
    chunks = [*loaded.visuals, *(c for _, c in loaded.meshes)]
    rr.send_chunks((c.with_entity_path(f"/{P}/robot{c.entity_path}") for c in chunks), recording=rec)
    for entity, frame in loaded.frames:  # each visual on its link's frame, under this run's prefix
        rec.log(f"/{P}/robot{entity}", rr.CoordinateFrame(f"{P}/{frame}"), static=True)
    root = f"{P}/{loaded.root}"
    # the URDF's root link is Pinocchio's world: attach it to the run's entity frame
    rec.log(f"{P}/robot/root", rr.Transform3D(parent_frame=f"tf#/{P}", child_frame=root), static=True)
    column = {name: i for i, name in enumerate(robot.joint_names)}
    assert robot.urdf is not None
    mimic = {j.name: j.mimic for j in robot.urdf.joints if j.mimic is not None}
    animated: list[_Joint] = []
    columns: list[int] = []
    for j in _urdf_joints(loaded.joints, f"{P}/"):
        follows = mimic.get(j.name)
        leader = j.name if j.name in column else follows[0] if follows is not None else None
        if j.moves and leader is not None and leader in column:
            if follows is not None and leader != j.name:
                j.scale, j.offset = follows[1], follows[2]
            animated.append(j)
            columns.append(column[leader])
            continue
        # fixed joints ignore the value; locked ones (and followers of locked leaders) stay at theirs
        value = float(robot.locked.get(j.name, 0.0))
        t, q = j.transforms(np.array([value]))
        rec.log(
            f"{P}/robot/static/{j.name}",
            rr.Transform3D(translation=t[0], quaternion=q[0], parent_frame=j.parent, child_frame=j.child),
            static=True,
        )
    names: set[str] = set()
    for i, j in enumerate(animated):  # one entity each: a joint's rows repeat its frame names
        name = re.sub(r"[^A-Za-z0-9_.\-]", "_", j.name) or f"joint{i}"
        name = name if name not in names else f"{name}_{i}"
        names.add(name)
        j.entity = f"{P}/robot/joints/{name}"
    return JointSet(animated), columns
