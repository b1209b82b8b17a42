"""Regenerate the shipped planar arms: ``python robots/generate.py``.

The URDF files beside this script are generated, committed, and checked by
``tests/test_robot.py::test_shipped_urdfs_are_up_to_date``.
"""

from __future__ import annotations

from pathlib import Path

from zdpin.planar import planar_urdf

HERE = Path(__file__).resolve().parent

#: The chapter's arms (SPEC §3): every link 1 m.
SHIPPED = {"planar5": [1.0] * 5, "planar3": [1.0] * 3}


def render() -> dict[str, str]:
    """File name → URDF text of every shipped planar arm."""
    return {f"{name}.urdf": planar_urdf(lengths, name=name) for name, lengths in SHIPPED.items()}


def main() -> None:
    for file_name, text in render().items():
        (HERE / file_name).write_text(text, encoding="utf-8")
        print(f"wrote {HERE / file_name}")


if __name__ == "__main__":
    main()
