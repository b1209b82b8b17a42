"""``zdpin inspect``: what zdpin sees in a URDF and what it chooses (tool frame, reference, meshes)."""

from __future__ import annotations

import argparse
import contextlib
import warnings
from pathlib import Path
from typing import Any


def add_inspect_parser(sub: Any) -> None:
    """The ``inspect`` subcommand's arguments."""
    p = sub.add_parser(
        "inspect",
        help="a URDF's joints, chains, tool frames, reference configuration and meshes",
        description="Print what zdpin sees in a URDF and what it chooses: joints (type, limits, mimic), chains "
        "of moving joints, candidate tool frames with the default marked and why, the reference configuration "
        "with sigma_min(J) there, and the mesh files found or missing.",
    )
    add_robot_args(p, frame_help="task frame (default: the tool frame zdpin picks)")


def add_robot_args(p: argparse.ArgumentParser, frame_help: str) -> None:
    """The robot options of run, compare, sweep and inspect: which arm, its task, its locks and files."""
    src = p.add_mutually_exclusive_group()
    src.add_argument("--robot", default="planar5", help="a named arm (see `zdpin robots`; default %(default)s)")
    src.add_argument("--urdf", metavar="PATH", help="any URDF (or .xacro) file")
    p.add_argument("--frame", help=frame_help)
    p.add_argument("--task", choices=["planar", "position", "pose"], help="task kind (default per robot)")
    p.add_argument("--lock", action="append", default=[], metavar="JOINT[=VALUE]", help="lock a joint (repeatable)")
    add_robot_file_args(p)


def add_robot_file_args(p: argparse.ArgumentParser) -> None:
    """``--package-dir`` and ``--xacro-arg`` (shared by run, compare and inspect)."""
    p.add_argument(
        "--package-dir",
        action="append",
        default=[],
        metavar="DIR",
        help="a folder holding ROS packages, for package:// meshes and $(find pkg) (repeatable; "
        "ROS_PACKAGE_PATH and AMENT_PREFIX_PATH are also searched)",
    )
    p.add_argument(
        "--xacro-arg",
        action="append",
        default=[],
        metavar="NAME:=VALUE",
        help="an argument of a .xacro file (repeatable; needs pip install 'zdpin[xacro]')",
    )


def robot_file_kwargs(args: argparse.Namespace) -> dict[str, Any]:
    """``package_dirs`` and ``xacro_args`` for :func:`~zdpin.robot.load_robot` from the arguments."""
    from zdpin.robot.xacro import parse_xacro_args

    return {
        "package_dirs": list(getattr(args, "package_dir", []) or []),
        "xacro_args": parse_xacro_args(getattr(args, "xacro_arg", []) or []) or None,
    }


_TREE_LINES = 60


def _limits(j: Any) -> str:
    if j.type == "continuous":
        return "unlimited"
    if j.lower is None or j.upper is None:
        return ""
    return f"[{j.lower:.4g}, {j.upper:.4g}]"


def cmd_inspect(args: argparse.Namespace) -> int:
    """Print the report; 0 unless the URDF cannot be read (then the error propagates)."""
    import numpy as np

    from zdpin.errors import ZdpinWarning
    from zdpin.robot import KNOWN_ROBOTS, load_robot
    from zdpin.robot.catalog import example_robot_data_share, robot_file
    from zdpin.robot.meshes import MeshResolver, is_mesh_file
    from zdpin.robot.tree import AmbiguousFrameError, chains, choose_tool_frame, excluded_reason, gripper_joints
    from zdpin.robot.urdf import build_model, read_urdf

    kw = robot_file_kwargs(args)
    source = args.urdf or args.robot
    if args.urdf:
        path = Path(args.urdf)
    elif args.robot in KNOWN_ROBOTS:
        path = robot_file(KNOWN_ROBOTS[args.robot], KNOWN_ROBOTS[args.robot].urdf)
    else:
        load_robot(args.robot)  # raises the unknown-name error with the list
        return 2
    dirs = [Path(d).resolve() for d in kw["package_dirs"]]
    with contextlib.suppress(Exception):  # optional: only for package:// of example-robot-data
        dirs.append(example_robot_data_share())
    urdf = read_urdf(path, kw["xacro_args"], dirs)
    full = build_model(urdf)
    moving = [j for j in urdf.joints if j.moves]
    independent = [j for j in moving if j.mimic is None]
    print(f"{urdf.name} ({path})")
    print(f"  {len(urdf.links)} links, {len(urdf.joints)} joints: {len(moving)} moving, {len(independent)} independent")
    print(f"  Pinocchio model: nq = {full.nq}, nv = {full.nv} (mimic followers follow their leader)")
    print("\njoints (moving):")
    grip = gripper_joints(urdf)
    for j in moving:
        extra = []
        if j.mimic is not None:
            extra.append(f"mimics {j.mimic[0]} (× {j.mimic[1]:g} + {j.mimic[2]:g})")
        if j.name in grip:
            extra.append("gripper")
        note = f"  {'; '.join(extra)}" if extra else ""
        print(f"  {j.name:<32} {j.type:<11} {_limits(j):<22}{note}")
    print("\ntree (link, then each joint → child link):")
    kids: dict[str, list[Any]] = {}
    for j in urdf.joints:
        kids.setdefault(j.parent, []).append(j)
    into = {j.child: j for j in urdf.joints}
    lines: list[str] = [f"  {urdf.root}"]
    stack = [(urdf.root, 1)]
    while stack and len(lines) <= _TREE_LINES:
        link, depth = stack.pop()
        for j in reversed(kids.get(link, [])):
            stack.append((j.child, depth + 1))
        if link != urdf.root:
            joint = into[link]
            lines.append(f"  {'  ' * (depth - 1)}{joint.name} ({joint.type}) → {link}")
    for line in lines[:_TREE_LINES]:
        print(line)
    if len(urdf.links) > _TREE_LINES:
        print(f"  … {len(urdf.links) - _TREE_LINES} more links")
    print("\nchains of moving joints (gripper joints and mimic followers not counted), longest first:")
    found = chains(urdf)
    for i, c in enumerate(found[:12]):
        print(f"  {i + 1}. {c.label()}: tip frames {', '.join(c.tips) or '(none usable)'}")
    if len(found) > 12:
        print(f"  … and {len(found) - 12} more")
    default: str | None = None
    try:
        choice = choose_tool_frame(urdf)
        default = choice.frame
        print(f"\ndefault tool frame: {choice.frame}  ({choice.reason})")
    except AmbiguousFrameError as exc:
        print("\ndefault tool frame: none, the tree is branched with no single answer; give --frame. Candidates:")
        for label, tips in exc.candidates.items():
            print(f"  {label}: {', '.join(tips)}")
    skipped = [lk for lk in urdf.links if excluded_reason(lk)]
    if skipped:
        shown = ", ".join(f"{lk} ({excluded_reason(lk)})" for lk in skipped[:8])
        print(f"  never chosen: {shown}{' …' if len(skipped) > 8 else ''}")
    if args.frame or not args.urdf or default is not None:
        lock = parse_locks(args.lock)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", ZdpinWarning)
            robot = load_robot(source, frame=args.frame, task=args.task, lock=lock, **kw)
        q_ref = np.asarray(robot.q_reference, dtype=float)
        s = np.linalg.svd(robot.jacobian(q_ref), compute_uv=False)
        values = robot.angles(q_ref)
        angles = ", ".join(f"{n}={a:.3g}" for n, a in zip(robot.joint_names, values, strict=True))
        print(f"\ntask: {robot.task} on {robot.frame!r} ({robot.frame_reason})")
        print(f"reference configuration: {robot.reference_source}")
        print(f"  {angles}")
        print(f"  sigma_min(J) = {s[-1]:.4g}, sigma_max(J) = {s[0]:.4g} there")
        if robot.locked:
            print(f"  locked: {', '.join(f'{k}={v:.3g}' for k, v in robot.locked.items())}")
    resolver = MeshResolver(path.parent.resolve(), tuple(dirs))
    uris = list(dict.fromkeys(m.uri for m in urdf.meshes))
    missing = resolver.missing(uris)
    bad = [u for u in uris if u not in missing and not is_mesh_file(resolver.resolve(u) or Path())]
    print(f"\nmeshes: {len(uris)} files named, {len(uris) - len(missing)} found, {len(missing)} missing")
    for u in missing[:20]:
        print(f"  missing: {u}")
    if len(missing) > 20:
        print(f"  … and {len(missing) - 20} more missing")
    for u in bad:
        print(f"  not a mesh (left out of recordings): {u}")
    return 0


def parse_locks(items: list[str] | None) -> dict[str, float | None] | None:
    """The ``--lock NAME[=VALUE]`` items as ``load_robot``'s ``lock`` (a joint without a value: at its reference)."""
    from zdpin.cli.parser import parse_floats

    if not items:
        return None
    out: dict[str, float | None] = {}
    for item in items:
        name, _, value = item.partition("=")
        out[name] = float(parse_floats(value, f"--lock {name}")[0]) if value else None
    return out
