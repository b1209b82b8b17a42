"""COLLADA visuals as binary triangle meshes: the same triangles in a fraction of the bytes a recording writes.

A COLLADA file is XML text: the Panda's ten visual meshes are 10.6 MB of it, and Rerun's file sink
compresses every byte it writes (LZ4), which made them most of a recorded run's fixed cost. The same
triangles as binary arrays (float32 positions and normals, uint32 indices, RGBA colours per vertex
from the materials; the vertices that triangles share stored once, split along edges sharper than
30° so that they shade as the file draws them) are 4.2 MB and cost a third as much to log (13 ms
against 42 ms).

A file is converted only when the result is the file's own geometry as Rerun would draw it:

- ``<up_axis>`` is ``Z_UP`` and ``<unit>`` is 1 m (COLLADA's defaults are ``Y_UP`` and 1 m);
- it has no ``<image>`` (textured meshes keep the file), and each mesh has one material colour;
- trimesh and pycollada read it, and the triangles take fewer bytes than the file.

Anything else (and any error while reading) keeps the file as it is (an ``Asset3D``). The arrays are
kept on disk, one ``.tri`` file per mesh file by its path, size and modification time, in
:func:`mesh_cache_dir`: the first run on a machine reads the COLLADA (about 1.4 s for the Panda's ten
files), later processes load the arrays (about 1.4 ms for the ten; they were ``.npz`` files, 10 ms).
Materials become opaque colours: a robot is drawn opaque.

A ``.tri`` file is a 24-byte header (``zdpintri``, then the vertex and triangle counts n and t as
little-endian uint64) and the arrays' bytes in order: positions and normals (float32, n × 3 each),
indices (uint32, t × 3), colours (uint8, n × 4). A file of any other length is not read.
"""

from __future__ import annotations

import contextlib
import hashlib
import os
import re
import tempfile
import warnings
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path
from typing import Any

import numpy as np
import rerun as rr

from zdpin.errors import ZdpinWarning
from zdpin.recording._common import Array

#: Set to a folder to keep the converted meshes there (default: $XDG_CACHE_HOME/zdpin or ~/.cache/zdpin).
CACHE_VARIABLE = "ZDPIN_CACHE_DIR"
#: Bumped when the conversion or the file format changes: older cached arrays are then not read.
FORMAT = 2
_MAGIC = b"zdpintri"
_HEADER = np.dtype([("magic", "S8"), ("n", "<u8"), ("t", "<u8")])
#: The arrays of a ``.tri`` file in order: field of Triangles, dtype, rows (n vertices or t triangles), width.
_ARRAYS = (
    ("positions", "<f4", "n", 3),
    ("normals", "<f4", "n", 3),
    ("indices", "<u4", "t", 3),
    ("colors", "u1", "n", 4),
)
_HEAD = 4096  # the bytes read for <up_axis> and <unit>, which come in <asset> at the top


def mesh3d(tri: Triangles) -> rr.Mesh3D:
    """The ``Mesh3D`` of converted triangles."""
    return rr.Mesh3D(
        vertex_positions=tri.positions,
        vertex_normals=tri.normals,
        triangle_indices=tri.indices,
        vertex_colors=tri.colors,
    )


def _srgb_table() -> Array:
    """uint8 linear → uint8 sRGB: COLLADA's material colours are linear, Rerun's vertex colours sRGB."""
    c = np.arange(256) / 255.0
    s = np.where(c <= 0.0031308, 12.92 * c, 1.055 * np.power(c, 1 / 2.4) - 0.055)
    return np.asarray(np.round(255.0 * s), dtype=np.uint8)


_SRGB = _srgb_table()


@dataclass(frozen=True)
class Triangles:
    """A mesh file's triangles in the file's frame.

    Attributes:
        positions: Vertices (n, 3) [m], float32.
        normals: Unit normals (n, 3), float32.
        indices: Triangles (t, 3), uint32 indices of vertices.
        colors: RGBA (n, 4), uint8, sRGB.
    """

    positions: Array
    normals: Array
    indices: Array
    colors: Array

    @property
    def nbytes(self) -> int:
        return int(self.positions.nbytes + self.normals.nbytes + self.indices.nbytes + self.colors.nbytes)


def mesh_cache_dir() -> Path:
    """The folder of the converted meshes.

    ``$ZDPIN_CACHE_DIR/meshes``, else ``$XDG_CACHE_HOME/zdpin/meshes`` or ``~/.cache/zdpin/meshes``.
    """
    given = os.environ.get(CACHE_VARIABLE)
    if given:
        return Path(given) / "meshes"
    base = os.environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
    return Path(base) / "zdpin" / "meshes"


def convertible(data: bytes) -> bool:
    """Whether a COLLADA document (its bytes) is one this module converts (module docstring)."""
    head = data[:_HEAD]
    up = re.search(rb"<up_axis>\s*([A-Z_]+)\s*</up_axis>", head)
    unit = re.search(rb"<unit\b[^>]*\bmeter\s*=\s*[\"']([^\"']+)[\"']", head)
    if up is None or up.group(1) != b"Z_UP":
        return False
    try:
        if unit is not None and float(unit.group(1)) != 1.0:
            return False
    except ValueError:
        return False
    return b"<image" not in data


@lru_cache(maxsize=1024)
def _cache_name(path: str, size: int, mtime_ns: int) -> str:
    """The cache file's name for a mesh file (a run asks two or three times per file; ``resolve`` is a few syscalls)."""
    key = f"{FORMAT}|{Path(path).resolve()}|{size}|{mtime_ns}"
    return f"{hashlib.sha256(key.encode()).hexdigest()[:32]}.tri"


def forget_cache_names() -> None:
    """Forget the cache file names worked out (``clear_caches``: what a new process knows)."""
    _cache_name.cache_clear()


def _cache_file(path: Path, size: int, mtime_ns: int) -> Path:
    return mesh_cache_dir() / _cache_name(str(path), size, mtime_ns)


def _read_cached(file: Path) -> Triangles | None:
    """The triangles kept in ``file``; ``None`` if it is missing, of another format or damaged."""
    try:
        data = np.fromfile(file, dtype=np.uint8)
    except (OSError, ValueError):
        return None
    if data.size < _HEADER.itemsize:
        return None
    head = data[: _HEADER.itemsize].view(_HEADER)[0]
    rows = {"n": int(head["n"]), "t": int(head["t"])}
    sizes = [rows[r] * width * np.dtype(dtype).itemsize for _, dtype, r, width in _ARRAYS]
    if head["magic"] != _MAGIC or data.size != _HEADER.itemsize + sum(sizes):
        return None
    arrays, offset = {}, _HEADER.itemsize
    for (name, dtype, r, width), size in zip(_ARRAYS, sizes, strict=True):
        arrays[name] = np.frombuffer(data, dtype=dtype, count=rows[r] * width, offset=offset).reshape(rows[r], width)
        offset += size
    found = Triangles(**arrays)
    return found if rows["t"] == 0 or int(found.indices.max()) < rows["n"] else None


#: Cache folders that could not be written, each warned about once per process.
_UNWRITABLE: set[Path] = set()


def _write_cached(file: Path, tri: Triangles) -> None:
    """Keep ``tri`` in ``file`` (written whole or not at all); a folder that cannot be written warns once."""
    try:
        file.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(dir=file.parent, suffix=".tmp")
    except OSError as exc:
        if file.parent not in _UNWRITABLE:
            _UNWRITABLE.add(file.parent)
            warnings.warn(
                f"the mesh cache {file.parent} cannot be written ({exc.strerror or exc}): COLLADA meshes are "
                f"converted again in every process; set {CACHE_VARIABLE} to a writable folder",
                ZdpinWarning,
                stacklevel=2,
            )
        return
    try:
        head = np.array([(_MAGIC, tri.positions.shape[0], tri.indices.shape[0])], dtype=_HEADER)
        with os.fdopen(fd, "wb") as fh:
            fh.write(head.tobytes())
            for name, dtype, _, _ in _ARRAYS:
                fh.write(np.ascontiguousarray(getattr(tri, name), dtype=dtype).tobytes())
        os.replace(tmp, file)
    except OSError:
        pass  # a full disk: the next process converts again
    finally:
        with contextlib.suppress(OSError):
            os.unlink(tmp)


def converted(path: Path) -> bool:
    """Whether the disk cache holds this file's triangles, for its present size and modification time.

    The file was read as COLLADA then, so it is one: there is no need to parse it again.
    """
    try:
        st = path.stat()
    except OSError:
        return False
    return _cache_file(path, st.st_size, st.st_mtime_ns).is_file()


def collada_triangles(path: Path) -> Triangles | None:
    """The triangles of the COLLADA file ``path``, node transforms applied.

    ``None`` when the file is to be recorded as it is (see the module docstring). Reads and writes
    the disk cache.
    """
    try:
        st = path.stat()
    except OSError:
        return None
    cached = _cache_file(path, st.st_size, st.st_mtime_ns)
    found = _read_cached(cached)
    if found is not None:
        return found
    try:
        data = path.read_bytes()
    except OSError:
        return None
    if not convertible(data):
        return None
    try:
        tri = _triangles(path)
    except Exception:  # a file trimesh cannot read is recorded as it is
        return None
    if tri is None or tri.nbytes >= len(data):
        return None
    _write_cached(cached, tri)
    return tri


def _triangles(path: Path) -> Triangles | None:
    """Read ``path`` with trimesh (pycollada underneath) and join its meshes into one.

    Each mesh is welded (a vertex that triangles share stored once) and split again along edges
    sharper than 30° (trimesh's ``smooth_shaded``), so that curved surfaces shade smoothly and CAD
    edges stay sharp, as the file's own normals draw them. ``None`` when a mesh's colour is not one
    material colour (vertex or face colours are left to the file).
    """
    import trimesh

    scene: Any = trimesh.load(path, force="scene")
    positions, normals, indices, colors = [], [], [], []
    offset = 0
    for node in scene.graph.nodes_geometry:
        transform, name = scene.graph[node]
        mesh = scene.geometry[name]
        if not isinstance(mesh, trimesh.Trimesh) or len(mesh.faces) == 0:
            continue
        visual: Any = mesh.visual
        material = getattr(visual, "material", None)
        textured = getattr(visual, "uv", None) is not None or getattr(material, "image", None) is not None
        if visual is None or visual.kind != "texture" or material is None or textured:
            return None
        color = np.asarray(material.main_color, dtype=np.uint8)
        mesh = mesh.copy()
        mesh.apply_transform(transform)
        mesh.merge_vertices(merge_norm=True)
        shaded = mesh.smooth_shaded
        n = len(shaded.vertices)
        positions.append(np.asarray(shaded.vertices, dtype=np.float32))
        normals.append(np.asarray(shaded.vertex_normals, dtype=np.float32))
        indices.append(np.asarray(shaded.faces, dtype=np.uint32) + np.uint32(offset))
        colors.append(np.tile(np.append(_SRGB[color[:3]], 255).astype(np.uint8), (n, 1)))
        offset += n
    if not positions:
        return None
    return Triangles(*(np.concatenate(a) for a in (positions, normals, indices, colors)))
