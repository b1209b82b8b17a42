"""One mesh resolver for kinematics, warnings and recordings: URIs to files, and which files are meshes.

A URDF names meshes as ``package://pkg/path``, ``file:///abs/path``, absolute paths or paths relative
to the URDF's folder. :class:`MeshResolver` turns each into a file, looking for packages in, in order:
the folders given (``package_dirs`` in Python, ``--package-dir`` on the command line), the URDF's own
folder and its parents, ``ROS_PACKAGE_PATH`` and ``AMENT_PREFIX_PATH`` (``<prefix>/share/<pkg>``).

A recording is something people share, so only files that are meshes by extension *and* by content
(:func:`is_mesh_file`: an STL, COLLADA, OBJ, glTF or GLB that parses) may go into one.
"""

from __future__ import annotations

import json
import os
import struct
import xml.parsers.expat
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field
from pathlib import Path

MESH_SUFFIXES = (".stl", ".dae", ".obj", ".gltf", ".glb")
_MAX_MESH_BYTES = 256 * 2**20  # larger files are not read (nor recorded)


def _env_dirs(var: str, suffix: str = "") -> list[Path]:
    return [Path(p) / suffix if suffix else Path(p) for p in os.environ.get(var, "").split(os.pathsep) if p]


@dataclass
class MeshResolver:
    """Resolves a URDF's mesh URIs to files.

    Attributes:
        urdf_dir: Folder of the URDF (relative paths start there, from any working directory).
        package_dirs: Folders that hold packages (``dir/pkg/...``) or are a package (``dir`` named ``pkg``).
    """

    urdf_dir: Path
    package_dirs: Sequence[Path] = ()
    _cache: dict[str, Path | None] = field(default_factory=dict, repr=False)

    def search_dirs(self) -> list[Path]:
        """Where ``package://`` URIs are looked for, in order (environment read now)."""
        ups = [self.urdf_dir, *list(self.urdf_dir.parents)[:3]]
        dirs = [*self.package_dirs, *ups, *_env_dirs("ROS_PACKAGE_PATH"), *_env_dirs("AMENT_PREFIX_PATH", "share")]
        out: list[Path] = []
        for d in dirs:
            if d not in out:
                out.append(d)
        return out

    def find_package(self, package: str) -> Path | None:
        """The folder of package ``package`` (``$(find pkg)`` in xacro), if any search folder has it."""
        for base in self.search_dirs():
            if base.name == package and base.is_dir():
                return base
            if (base / package).is_dir():
                return base / package
        return None

    def resolve(self, uri: str) -> Path | None:
        """The file a mesh URI names, if it exists (absolute, resolved); ``None`` if not found."""
        if uri in self._cache:
            return self._cache[uri]
        found = self._resolve(uri)
        self._cache[uri] = found
        return found

    def _resolve(self, uri: str) -> Path | None:
        if uri.startswith("package://"):
            package, _, rest = uri[len("package://") :].partition("/")
            for base in self.search_dirs():
                for candidate in (base / package / rest, base / rest if base.name == package else None):
                    if candidate is not None and candidate.is_file():
                        return candidate.resolve()
            return None
        path = Path(uri[len("file://") :] if uri.startswith("file://") else uri)
        if not path.is_absolute():
            path = self.urdf_dir / path
        return path.resolve() if path.is_file() else None

    def missing(self, uris: Iterable[str]) -> list[str]:
        """The URIs that resolve to no file, each once, in first-seen order."""
        out: list[str] = []
        for uri in uris:
            if uri not in out and self.resolve(uri) is None:
                out.append(uri)
        return out


def is_mesh_file(path: Path) -> bool:
    """Whether ``path`` is a mesh by extension and by content: an STL (binary or ASCII), a COLLADA
    document, an OBJ, a glTF JSON or a GLB container that parses. Reads at most the file's head
    (STL, GLB, OBJ) or the whole file when under 256 MB (COLLADA, glTF)."""
    suffix = path.suffix.lower()
    try:
        if suffix not in MESH_SUFFIXES or not path.is_file():
            return False
        size = path.stat().st_size
        if size == 0 or size > _MAX_MESH_BYTES:
            return False
        with path.open("rb") as fh:
            head = fh.read(4096)
            if suffix == ".stl":
                return _is_stl(head, size)
            if suffix == ".glb":
                return len(head) >= 12 and head[:4] == b"glTF" and struct.unpack("<II", head[4:12])[1] == size
            if suffix == ".obj":
                return _is_obj(head)
            fh.seek(0)
            data = fh.read()
    except OSError:
        return False
    if suffix == ".dae":
        return _is_collada(data)
    try:  # .gltf
        doc = json.loads(data)
    except (ValueError, UnicodeDecodeError):
        return False
    return isinstance(doc, dict) and isinstance(doc.get("asset"), dict)


def _is_collada(data: bytes) -> bool:
    """Whether ``data`` is well-formed XML whose root element is ``COLLADA`` (any namespace).

    A bare expat parse (no tree built): 0.6× the time of ElementTree's on the Panda's meshes.
    """
    parser = xml.parsers.expat.ParserCreate(namespace_separator="}")
    root: list[str] = []

    def first(name: str, attrs: object) -> None:
        root.append(name)
        parser.StartElementHandler = None  # the root is all that is looked at

    parser.StartElementHandler = first
    try:
        parser.Parse(data, True)
    except (xml.parsers.expat.ExpatError, ValueError, LookupError):
        return False
    return bool(root) and root[0].split("}")[-1] == "COLLADA"


def _is_stl(head: bytes, size: int) -> bool:
    if len(head) >= 84:
        (n,) = struct.unpack("<I", head[80:84])
        if 84 + 50 * n == size:
            return True
    text = head.lstrip().lower()
    return text.startswith(b"solid") and (b"facet" in text or b"endsolid" in text)


_OBJ_KEYS = {b"v", b"vt", b"vn", b"vp", b"f", b"l", b"p", b"o", b"g", b"s", b"usemtl", b"mtllib", b"#"}


def _is_obj(head: bytes) -> bool:
    lines = head.splitlines()[:-1] or head.splitlines()  # the last line may be cut
    vertices = 0
    for line in lines:
        word = line.strip().split(b" ", 1)[0].split(b"\t", 1)[0]
        if not word:
            continue
        if word.startswith(b"#"):
            continue
        if word not in _OBJ_KEYS:
            return False
        vertices += word == b"v"
    return vertices > 0
