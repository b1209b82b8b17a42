"""Code metrics of a zdpin tree.

The longest functions, and the modules that import another module's underscore names.

Usage: python benchmarks/code_metrics.py [TREE]   (default: this tree)
"""

from __future__ import annotations

import ast
import sys
from pathlib import Path


def main() -> None:
    root = Path(sys.argv[1] if len(sys.argv) > 1 else Path(__file__).resolve().parents[1])
    lengths: list[tuple[int, str]] = []
    crossing: dict[str, set[str]] = {}
    for path in sorted((root / "zdpin").rglob("*.py")):
        module = ".".join(path.relative_to(root).with_suffix("").parts)
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
            if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
                lengths.append(((node.end_lineno or node.lineno) - node.lineno + 1, f"{module}.{node.name}"))
            if isinstance(node, ast.ImportFrom) and node.module and node.module.startswith("zdpin"):
                private = {a.name for a in node.names if a.name.startswith("_") and not a.name.startswith("__")}
                if private and node.module != module:
                    crossing.setdefault(module, set()).update(private)
    print("longest functions (lines, with docstrings):")
    for n, name in sorted(lengths, reverse=True)[:8]:
        print(f"  {n:4d}  {name}")
    print(f"modules importing another module's underscore names: {len(crossing)}")
    for module, names in sorted(crossing.items()):
        print(f"  {module}: {', '.join(sorted(names))}")


if __name__ == "__main__":
    main()
