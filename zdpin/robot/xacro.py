"""xacro files (how most ROS arms ship): expanded to URDF text with the optional ``xacro`` package.

``$(find pkg)`` resolves through the same package folders as meshes (:class:`~zdpin.robot.meshes.MeshResolver`:
``package_dirs`` / ``--package-dir``, the file's folder and its parents, ``ROS_PACKAGE_PATH``,
``AMENT_PREFIX_PATH``), so no ROS installation is needed.
"""

from __future__ import annotations

import contextlib
import io
import threading
from collections.abc import Iterator, Mapping, Sequence
from pathlib import Path
from typing import Any

from zdpin.errors import ConfigError, RobotFileError
from zdpin.robot.meshes import MeshResolver

_LOCK = threading.Lock()  # xacro keeps its state in module globals


def parse_xacro_args(items: Sequence[str]) -> dict[str, str]:
    """``["name:=value", ...]`` (``--xacro-arg``) as a mapping.

    Raises:
        ConfigError: an item without ``:=`` or with an empty name.
    """
    out: dict[str, str] = {}
    for item in items:
        name, sep, value = item.partition(":=")
        if not sep or not name.strip():
            raise ConfigError(f"--xacro-arg must be NAME:=VALUE, got {item!r}")
        out[name.strip()] = value
    return out


@contextlib.contextmanager
def _find_through(resolver: MeshResolver, module: Any) -> Iterator[None]:
    """Make xacro's ``$(find pkg)`` use the resolver's package folders."""

    def find(pkg: str) -> str:
        found = resolver.find_package(pkg)
        if found is None:
            dirs = ", ".join(str(d) for d in resolver.search_dirs()[:6])
            raise RobotFileError(
                f"xacro: $(find {pkg}) found no package {pkg!r}; add its parent folder with --package-dir "
                f"(package_dirs= in Python); looked in: {dirs}"
            )
        return str(found)

    old = module._eval_find
    old_dict = module._eval_dict.get("find")
    module._eval_find = find
    module._eval_dict["find"] = find
    try:
        yield
    finally:
        module._eval_find = old
        module._eval_dict["find"] = old_dict


def expand_xacro(path: Path, args: Mapping[str, str], package_dirs: Sequence[Path] = ()) -> str:
    """The URDF text a xacro file expands to.

    Raises:
        RobotFileError: the ``xacro`` extra is missing (one line: how to install it), or the file does
            not expand (xacro's reason, one line).
    """
    try:
        import xacro
        import xacro.substitution_args as subst
    except ImportError:
        raise RobotFileError(
            f"{path.name} is a xacro file: expanding it needs the xacro extra (pip install 'zdpin[xacro]'), "
            "or expand it yourself (xacro FILE > FILE.urdf)"
        ) from None
    resolver = MeshResolver(path.parent.resolve(), tuple(Path(d).resolve() for d in package_dirs))
    with _LOCK, _find_through(resolver, subst), contextlib.redirect_stderr(io.StringIO()) as err:
        try:
            doc = xacro.process_file(str(path), mappings=dict(args))
        except Exception as exc:  # xacro raises its own and plain exceptions with the reason
            reason = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
            extra = err.getvalue().strip().splitlines()
            where = f" ({extra[-1].strip()})" if extra and "when processing" in " ".join(extra) else ""
            raise RobotFileError(f"cannot expand xacro file {path}: {reason}{where}") from exc
    text: str = doc.toprettyxml(indent="  ")
    return text
