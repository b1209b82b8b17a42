"""The documentation: the site builds warning-free, docstrings cite pages that exist, the theory's numbers hold."""

from __future__ import annotations

import importlib.util
import os
import re
import subprocess
import sys
from pathlib import Path
from types import ModuleType

import pytest

ROOT = Path(__file__).resolve().parents[1]
THEORY = ROOT / "docs" / "theory.md"
CITATION = re.compile(r"docs/theory\.md#([A-Za-z0-9_-]+)")


@pytest.fixture(scope="module")
def site(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The site built by ``mkdocs build --strict`` (any warning fails the build)."""
    out = tmp_path_factory.mktemp("site")
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(ROOT), os.environ.get("PYTHONPATH", "")])}
    proc = subprocess.run(
        [sys.executable, "-m", "mkdocs", "build", "--strict", "-f", str(ROOT / "mkdocs.yml"), "-d", str(out)],
        cwd=ROOT,
        env=env,
        capture_output=True,
        text=True,
    )
    assert proc.returncode == 0, f"mkdocs build --strict failed:\n{proc.stdout}\n{proc.stderr}"
    return out


@pytest.fixture(scope="module")
def stability() -> ModuleType:
    """docs/scripts/stability.py, imported by path."""
    spec = importlib.util.spec_from_file_location("zdpin_docs_stability", ROOT / "docs" / "scripts" / "stability.py")
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def _sources() -> list[Path]:
    return sorted((ROOT / "zdpin").rglob("*.py"))


def test_site_builds_with_every_page(site: Path) -> None:
    for page in ("index.html", "guide/index.html", "theory/index.html", "api/solvers/index.html"):
        assert (site / page).is_file(), page
    api = (site / "api" / "solvers" / "index.html").read_text(encoding="utf-8")
    assert 'id="zdpin.solvers.make_solver"' in api  # the reference is generated from the docstrings


def test_no_source_cites_the_spec() -> None:
    offenders = [
        f"{path.relative_to(ROOT)}:{i}"
        for path in _sources()
        for i, line in enumerate(path.read_text(encoding="utf-8").splitlines(), 1)
        if "SPEC §" in line
    ]
    assert not offenders, f"cite docs/theory.md#<anchor> instead of SPEC §: {offenders}"


def test_every_cited_theory_anchor_exists(site: Path) -> None:
    html = (site / "theory" / "index.html").read_text(encoding="utf-8")
    anchors = set(re.findall(r'id="([^"]+)"', html))
    cited = {
        (anchor, str(path.relative_to(ROOT)))
        for path in _sources()
        for anchor in CITATION.findall(path.read_text("utf-8"))
    }
    assert cited, "no docstring cites docs/theory.md"
    missing = sorted((a, f) for a, f in cited if a not in anchors)
    assert not missing, f"docs/theory.md has no such section: {missing}"


@pytest.mark.parametrize(
    ("formula", "row"),
    [
        ("euler", "| Euler |"),
        ("taylor (4-instant, a = 1/2)", "| Taylor (chapter, a = 1/2) |"),
        ("zead4 (4-instant, a = 1/4)", "| `zead4` (a = 1/4) |"),
        ("zead5", '| `zead5` ("5-IFD") |'),
        ("zead6", "| `zead6` |"),
        ("zead7", "| `zead7` |"),
    ],
)
def test_stated_stable_interval_is_the_computed_one(stability: ModuleType, formula: str, row: str) -> None:
    coefficients = stability.FORMULAS[formula]
    assert sum(coefficients) == 0  # consistency, exactly
    assert sum(c * (1 - j) for j, c in enumerate(coefficients)) == 1
    interval = stability.stable_interval(coefficients)
    assert interval is not None
    lines = [
        line for line in THEORY.read_text(encoding="utf-8").splitlines() if line.startswith(row) and "0 < h <" in line
    ]
    assert len(lines) == 1, row
    assert f"0 < h < {interval[1]:.4g} |" in lines[0], (lines[0], interval)
    order = stability.order(coefficients)
    assert f"| {order} | τ{'²³⁴⁵'[order - 1]} |" in lines[0]


def test_taylor_rule_edge_and_family_bound(stability: ModuleType) -> None:
    taylor = stability.FORMULAS["taylor (4-instant, a = 1/2)"]
    assert (
        stability.radius(stability.char_poly(taylor, 0.99)) < 1.0 < stability.radius(stability.char_poly(taylor, 1.01))
    )
    F = stability.Frac
    for a in (F(1, 10), F(1, 5), F(1, 4), F(1, 3), F(3, 5)):
        family = [F(1, 2) + a, -3 * a, 3 * a - F(1, 2), -a]
        edge = stability.stable_interval(family)[1]
        assert edge == pytest.approx(min(8 * float(a), 1 / (2 * float(a))), abs=1e-6), a


def test_backward_differences_have_their_order(stability: ModuleType) -> None:
    for q, d in stability.BACKWARD.items():
        assert stability.backward_order(d) == q


def test_integration_enhanced_and_settling_figures(stability: ModuleType) -> None:
    text = THEORY.read_text(encoding="utf-8")
    taylor = stability.FORMULAS["taylor (4-instant, a = 1/2)"]
    assert f"0 < h₂ < {stability.h2_limit(taylor, 0.1):.4f}" in text
    assert f"{stability.sbp_settling_bound(0.5):.4f}" in text


@pytest.mark.parametrize("name", ["edtzd-k", "tdtzd-u"])
def test_chapter_models_follow_the_oblique_right_inverse(name: str) -> None:
    """docs/theory.md#row-space-drift: from J_0⁺ the estimate follows J_0ᵀ(J_k J_0ᵀ)⁻¹, not J_k⁺."""
    import numpy as np

    from zdpin.solvers import make_solver

    rng = np.random.default_rng(3)
    A, B = 2.0 * rng.standard_normal((2, 5)), rng.standard_normal((2, 5))
    tau, steps = 1e-2, 300
    solver = make_solver(name, tau=tau, h=0.3)
    solver.reset(A)
    for k in range(steps):
        t = k * tau
        solver.estimate(A + B * np.sin(t))
        solver.step(A + B * np.sin(t), B * np.cos(t))
    J = A + B * np.sin(steps * tau)
    X = solver.estimate(J)
    oblique = A.T @ np.linalg.inv(J @ A.T)
    to_oblique, to_pinv = np.linalg.norm(X - oblique), np.linalg.norm(X - np.linalg.pinv(J))
    assert to_oblique < 1e-2 * to_pinv, (to_oblique, to_pinv)


def test_stated_noise_figures(stability: ModuleType) -> None:
    """docs/theory.md#noise-tolerant: c/γ, rejection by the integral, b/λ, and the h₂ edge."""
    euler = stability.FORMULAS["euler"]
    taylor = stability.FORMULAS["taylor (4-instant, a = 1/2)"]
    assert stability.simulate_scalar(euler, 0.3, noise=1e-3) == pytest.approx(1e-3 / 0.3, rel=1e-9)
    assert abs(stability.simulate_scalar(euler, 0.3, 0.1, noise=1e-3)) < 1e-12
    assert stability.simulate_scalar(euler, 0.3, 0.1, b=1e-6) == pytest.approx(1e-5, rel=1e-6)
    edge = stability.h2_limit(taylor, 0.1)
    assert abs(stability.simulate_scalar(taylor, 0.1, 0.98 * edge)) < 1e-6
    assert not abs(stability.simulate_scalar(taylor, 0.1, 1.02 * edge)) < 1e6
