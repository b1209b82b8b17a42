"""The kinematic tree of a URDF: chains of moving joints, and the tool frame a user would pick.

The default tool frame (:func:`choose_tool_frame`) is found on the longest chain of moving joints
(mimic followers and finger joints do not count): a frame named like a tool (``tool0``, ``*_tcp``,
``*tool*``, ``end_effector*``, ``*_ee*``, ``flange``, ``*gripper*``, ``*hand*``) at its end; else the
leaf link of that chain. Sensors (camera, imu, laser, depth, ...), collision helpers, fingers and
links no joint moves are never chosen. Where several chains are equally long (humanoids, dual arms)
there is no single answer: :class:`AmbiguousFrameError` lists the candidate tip frames per chain.
"""

from __future__ import annotations

import re
from dataclasses import dataclass

from zdpin.errors import RobotModelError
from zdpin.robot.urdf import UrdfJoint, UrdfText

# a frame named like a tool, best first (a lower index wins)
_TOOL_PATTERNS = [
    r"(^|_)tcp($|_)",
    r"tool0$",
    r"tool",
    r"end_?effector",
    r"(^|_)ee($|_)|_eef|eef_|(^|_)ee_?link",
    r"flange",
    r"gripper",
    r"hand",
]
_MOUNT_RANK = 6  # from "gripper" on: the nearest frame of the pattern wins
_FRAME_WORD = re.compile(r"frame|center|centre|point", re.I)
_SENSOR = re.compile(
    r"camera|depth|color|rgb|optical|imu|laser|lidar|sonar|sensor|kinect|realsense|(^|_)ir(_|$)|(^|_)ft(_|$)|"
    r"mocap|head_cam|_cam(_|$)|^cam_",
    re.I,
)
_HELPER = re.compile(r"collision|(^|_)sc($|_)|_sc_|(^|_)inertia|dummy|virtual|(^|_)fake", re.I)
_FINGER = re.compile(
    r"finger|knuckle|(^|_)pad($|_)|jaw|thumb|claw|phalan|(^|_)nail|(^|_)(index|middle|ring|little|pinky|mrl)(_|$)",
    re.I,
)


class AmbiguousFrameError(RobotModelError):
    """A branched tree with several equally long chains and no single tool frame.

    Attributes:
        candidates: chain description → the candidate tip frames of that chain.
    """

    def __init__(self, message: str, candidates: dict[str, list[str]]) -> None:
        super().__init__(message)
        self.candidates = candidates


def excluded_reason(name: str) -> str | None:
    """Why a frame of this name is never a default tool frame (``None``: it may be one)."""
    if _SENSOR.search(name):
        return "a sensor"
    if _HELPER.search(name):
        return "a collision or helper frame"
    if _FINGER.search(name):
        return "a finger"
    return None


@dataclass(frozen=True)
class Chain:
    """A chain of moving joints from the root to a tip.

    Attributes:
        joints: The counted (independent, non-finger) moving joints, root first.
        tips: Frames after the last counted joint that may be a tool frame, nearest first.
    """

    joints: tuple[str, ...]
    tips: tuple[str, ...]

    def label(self) -> str:
        if not self.joints:
            return "(no joint)"
        first, last = self.joints[0], self.joints[-1]
        return f"{len(self.joints)} joints {first} … {last}" if len(self.joints) > 2 else " → ".join(self.joints)


@dataclass(frozen=True)
class ToolFrameChoice:
    """The default tool frame and why.

    Attributes:
        frame: The frame chosen.
        reason: Why, in words (printed by ``zdpin inspect``).
        chains: The longest chains (one, unless the choice was made among several).
    """

    frame: str
    reason: str
    chains: tuple[Chain, ...]


def _children(urdf: UrdfText) -> dict[str, list[UrdfJoint]]:
    out: dict[str, list[UrdfJoint]] = {}
    for j in urdf.joints:
        out.setdefault(j.parent, []).append(j)
    return out


def gripper_joints(urdf: UrdfText) -> set[str]:
    """Moving joints of a gripper or hand: named or moving like a finger; a joint with a mimic follower
    on the same parent link (two jaws driven together); or a joint named ``*gripper*`` below which only
    gripper joints move."""
    out = set()
    paired = {(f.mimic[0], f.parent) for f in urdf.joints if f.mimic is not None}
    kids = _children(urdf)
    for j in urdf.joints:
        if j.moves and (_FINGER.search(j.name) or _FINGER.search(j.child) or (j.name, j.parent) in paired):
            out.add(j.name)
    for j in urdf.joints:
        if j.moves and j.name not in out and "gripper" in j.name.lower():
            below, stack = [], [j.child]
            while stack:
                for k in kids.get(stack.pop(), []):
                    below.append(k)
                    stack.append(k.child)
            if all(not k.moves or k.mimic is not None or k.name in out for k in below):
                out.add(j.name)
    return out


def chains(urdf: UrdfText) -> list[Chain]:
    """Every chain of counted moving joints that ends at a tip (a link below which no counted joint
    follows), with its candidate tool frames; longest first."""
    kids = _children(urdf)
    child_of = {j.name: j.child for j in urdf.joints}
    grip = gripper_joints(urdf)

    def _counts(j: UrdfJoint) -> bool:  # a joint that lengthens a chain: moving, independent, not a gripper's
        return j.moves and j.mimic is None and j.name not in grip

    def counted_below(link: str) -> bool:
        stack = [link]
        while stack:
            for j in kids.get(stack.pop(), []):
                if _counts(j):
                    return True
                if not j.moves:
                    stack.append(j.child)
        return False

    def tips_after(link: str) -> list[str]:
        """Frames reached from ``link`` through fixed joints, nearest first (through a sensor too, e.g. a
        force-torque sensor before the gripper, but an excluded frame is not listed)."""
        found: list[str] = [link] if excluded_reason(link) is None else []
        frontier = [link]
        while frontier:
            nxt = []
            for lk in frontier:
                for j in kids.get(lk, []):
                    if not j.moves:
                        if excluded_reason(j.child) is None:
                            found.append(j.child)
                        nxt.append(j.child)
            frontier = nxt
        return found

    out: list[Chain] = []
    stack: list[tuple[str, tuple[str, ...]]] = [(urdf.root, ())]
    while stack:  # depth-first, iterative (a 2000-link chain must not hit the recursion limit)
        link, path = stack.pop()
        for j in reversed(kids.get(link, [])):
            if _counts(j):
                stack.append((j.child, (*path, j.name)))
            elif not j.moves:
                stack.append((j.child, path))
        if path and link == child_of[path[-1]] and not counted_below(link):
            out.append(Chain(path, tuple(tips_after(link))))
    out.sort(key=lambda c: -len(c.joints))
    return out


def _tool_rank(name: str) -> int | None:
    low = name.lower()
    for i, pat in enumerate(_TOOL_PATTERNS):
        if re.search(pat, low):
            return i
    return None


def _best_tip(chain: Chain) -> tuple[str, str] | None:
    """The chain's tool-like frame (and why), else its leaf link; ``None`` if it has no usable frame."""
    ranked = [(r, i, t) for i, t in enumerate(chain.tips) if (r := _tool_rank(t)) is not None]
    if ranked:
        # best pattern; then a name that says it is a frame (gripper_frame_link, *_center); then the
        # farthest (a tcp beyond the flange), but for a gripper or hand the nearest, its mount (its
        # other links are its parts)
        def key(x: tuple[int, int, str]) -> tuple[int, bool, int]:
            return (x[0], not _FRAME_WORD.search(x[2]), x[1] if x[0] >= _MOUNT_RANK else -x[1])

        r, _, tip = min(ranked, key=key)
        return tip, f"named like a tool ({_TOOL_PATTERNS[r]!r}) at the end of the longest chain"
    if chain.tips:
        return chain.tips[-1], "the leaf link of the longest chain (no frame there is named like a tool)"
    return None


def choose_tool_frame(urdf: UrdfText) -> ToolFrameChoice:
    """The tool frame a user would pick (module docstring), or an error listing the candidates.

    Raises:
        AmbiguousFrameError: several equally long chains (a branched tree) and no single answer.
        RobotModelError: no chain of moving joints ends at a usable frame.
    """
    found = [c for c in chains(urdf) if c.tips]
    if not found:
        raise RobotModelError(f"{urdf.file_name}: no chain of moving joints ends at a usable tool frame; give one")
    longest = [c for c in found if len(c.joints) == len(found[0].joints)]
    if len(longest) == 1:
        tip = _best_tip(longest[0])
        assert tip is not None
        return ToolFrameChoice(tip[0], tip[1], (longest[0],))
    # several chains as long: a single tool-like frame among them still decides
    tool_like = [(c, t) for c in longest for t in c.tips if _tool_rank(t) is not None]
    if len(tool_like) == 1 or (tool_like and len({id(c) for c, _ in tool_like}) == 1):
        chain = tool_like[0][0]
        tip = _best_tip(chain)
        assert tip is not None
        return ToolFrameChoice(tip[0], tip[1] + " (the only chain with one)", tuple(longest))
    candidates = {c.label(): list(c.tips) for c in longest}
    listing = "; ".join(f"chain {i + 1} ({label}): {', '.join(t)}" for i, (label, t) in enumerate(candidates.items()))
    raise AmbiguousFrameError(
        f"{urdf.file_name} is a branched tree with {len(longest)} chains of {len(longest[0].joints)} moving joints "
        f"and no single tool frame; choose one with --frame (frame= in Python). Candidate tip frames: {listing}",
        candidates,
    )
