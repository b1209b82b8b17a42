"""Check the formulas of docs/theory.md numerically: orders and stable intervals of h (and h₂).

    python docs/scripts/stability.py

A discrete ZD rule is a derivative formula τẋ_k ≈ Σ_j c_j x_{k+1−j} (c_0 multiplies x_{k+1}) applied
to the ZD design. Linearised about a right inverse the residual obeys Σ_j c_j e_{k+1−j} = −h e_k,
whose characteristic polynomial is p_h(z) = Σ_j c_j z^{s−1−j} + h z^{s−2}. This script finds, for
each formula, the open interval of h > 0 on which every root of p_h lies strictly inside the unit
circle, by a fine scan refined by bisection, and the largest stable h₂ of the integration-enhanced
rule, whose polynomial is (z − 1) p_h(z) + h₂ z^{s−1}.
"""

from __future__ import annotations

import math
from fractions import Fraction as Frac

import numpy as np

#: The derivative formulas of docs/theory.md (newest first).
FORMULAS: dict[str, list[Frac]] = {
    "euler": [Frac(1), Frac(-1)],
    "taylor (4-instant, a = 1/2)": [Frac(1), Frac(-3, 2), Frac(1), Frac(-1, 2)],
    "zead4 (4-instant, a = 1/4)": [Frac(3, 4), Frac(-3, 4), Frac(1, 4), Frac(-1, 4)],
    "zead5": [Frac(c, 18) for c in (8, 1, -6, -5, 2)],
    "zead6": [Frac(13, 24), Frac(-1, 4), Frac(-1, 12), Frac(-1, 6), Frac(-1, 8), Frac(1, 12)],
    "zead7": [Frac(c, 240) for c in (93, 47, -90, -90, 25, 27, -12)],
}

#: Backward differences τẋ_k ≈ Σ_j d_j x_{k−j} used for J̇ unknown, by order.
BACKWARD: dict[int, list[Frac]] = {
    1: [Frac(1), Frac(-1)],
    2: [Frac(3, 2), Frac(-2), Frac(1, 2)],
    3: [Frac(11, 6), Frac(-3), Frac(3, 2), Frac(-1, 3)],
    4: [Frac(25, 12), Frac(-4), Frac(3), Frac(-4, 3), Frac(1, 4)],
}


def order(c: list[Frac]) -> int:
    """Order q of τẋ_k ≈ Σ_j c_j x_{k+1−j}: the moments Σ_j c_j (1 − j)^p / p! are δ_{p1} for p ≤ q."""
    for p in range(len(c) + 2):
        moment = sum(cj * Frac(1 - j) ** p for j, cj in enumerate(c)) / math.factorial(p)
        if moment != (1 if p == 1 else 0):
            return p - 1
    return len(c)


def backward_order(d: list[Frac]) -> int:
    """Order of the backward difference τẋ_k ≈ Σ_j d_j x_{k−j}."""
    for p in range(len(d) + 2):
        moment = sum(dj * Frac(-j) ** p for j, dj in enumerate(d)) / math.factorial(p)
        if moment != (1 if p == 1 else 0):
            return p - 1
    return len(d)


def radius(poly: np.ndarray) -> float:
    """Largest root modulus of a polynomial (coefficients, highest power first)."""
    return float(max(abs(np.roots(poly))))


def char_poly(c: list[Frac], h: float) -> np.ndarray:
    """p_h(z) = Σ_j c_j z^{s−1−j} + h z^{s−2}, highest power first."""
    p = np.array([float(x) for x in c])
    p[1] += h
    return p


def ie_poly(c: list[Frac], h: float, h2: float) -> np.ndarray:
    """(z − 1) p_h(z) + h₂ z^{s−1} of the integration-enhanced rule."""
    p = np.polymul([1.0, -1.0], char_poly(c, h))
    p[1] += h2  # degree s: the h₂ term multiplies z^{s−1}
    return p


def _edge(f, lo: float, hi: float) -> float:
    """Bisect the point where the predicate f turns from True (lo) to False (hi)."""
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if f(mid) else (lo, mid)
    return 0.5 * (lo + hi)


def stable_interval(c: list[Frac], h_max: float = 4.0, n: int = 4000) -> tuple[float, float] | None:
    """The first interval (0, b) of h on which p_h is Schur stable (None if none starts at 0+)."""
    stable = lambda h: radius(char_poly(c, h)) < 1.0 - 1e-12  # noqa: E731
    grid = np.linspace(h_max / n, h_max, n)
    flags = [stable(h) for h in grid]
    if not flags[0]:
        return None
    first_bad = next((i for i, f in enumerate(flags) if not f), None)
    if first_bad is None:
        return (0.0, h_max)
    return (0.0, _edge(stable, float(grid[first_bad - 1]), float(grid[first_bad])))


def h2_limit(c: list[Frac], h: float) -> float:
    """Largest h₂ with (z − 1) p_h(z) + h₂ z^{s−1} Schur stable, scanning from 0+."""
    stable = lambda h2: radius(ie_poly(c, h, h2)) < 1.0 - 1e-12  # noqa: E731
    grid = np.linspace(1e-4, 8.0, 16000)
    first_bad = next(i for i, g in enumerate(grid) if not stable(g))
    return _edge(stable, float(grid[first_bad - 1]), float(grid[first_bad]))


def best_h(c: list[Frac], interval: tuple[float, float]) -> tuple[float, float]:
    """The h in the interval with the smallest spectral radius, and that radius."""
    hs = np.linspace(interval[0], interval[1], 4001)[1:-1]
    rs = [radius(char_poly(c, h)) for h in hs]
    i = int(np.argmin(rs))
    return float(hs[i]), float(rs[i])


def residual_slopes(c: list[Frac], h: float, taus: tuple[float, ...] = (1e-2, 5e-3, 2.5e-3)) -> list[float]:
    """Max steady-state ‖J X − I‖_F of the rule on a smooth 2×5 J(t) = A + B sin 4t + C cos 4t (J̇ exact).

    X_{k+1} = (F_k − Σ_{j≥1} c_j X_{k+1−j}) / c_0 with F_k = −τ X_k J̇_k X_k − h (X_k J_k X_k − X_k);
    Euler steps until the history is full. Returns the residuals, one per τ.
    """
    rng = np.random.default_rng(7)
    A, B, C = (rng.standard_normal((2, 5)) for _ in range(3))
    A *= 2.0
    B *= 0.3
    C *= 0.3
    J = lambda t: A + B * np.sin(4 * t) + C * np.cos(4 * t)  # noqa: E731
    Jd = lambda t: 4 * B * np.cos(4 * t) - 4 * C * np.sin(4 * t)  # noqa: E731
    cf = [float(x) for x in c]
    out = []
    for tau in taus:
        steps = round(8.0 / tau)
        hist = [np.linalg.pinv(J(0.0))]  # newest first
        worst = 0.0
        for k in range(steps):
            t = k * tau
            X = hist[0]
            Jk = J(t)
            F_k = -tau * X @ Jd(t) @ X - h * (X @ Jk @ X - X)
            if len(hist) < len(cf) - 1:
                Xn = X + F_k  # Euler start
            else:
                Xn = (F_k - sum(cf[j] * hist[j - 1] for j in range(1, len(cf)))) / cf[0]
            hist = [Xn, *hist][: len(cf) - 1]
            if k * tau > 4.0:  # the start-up transient of the slow (small-h) rules decays by then
                worst = max(worst, float(np.linalg.norm(J(t + tau) @ Xn - np.eye(2))))
        out.append(worst)
    return out


def simulate_scalar(c: list[Frac], h: float, h2: float = 0.0, noise: float = 0.0, b: float = 0.0, steps: int = 20000):
    """The linearised scalar rule Σ_j c_j e_{k+1−j} = −h e_k − h₂ Σ_{i≤k} e_i + ν_k, from e = 1.

    ν_k = noise + b k is the additive noise already multiplied by τ (constant ``noise``, linear slope ``b``).
    Returns the last value of e.
    """
    cf = [float(x) for x in c]
    hist = [1.0] * (len(cf) - 1)  # newest first
    total = 0.0
    for k in range(steps):
        total += hist[0]
        rhs = -h * hist[0] - h2 * total + noise + b * k - sum(cf[j] * hist[j - 1] for j in range(1, len(cf)))
        hist = [rhs / cf[0], *hist[:-1]]
        if not math.isfinite(hist[0]) or abs(hist[0]) > 1e12:
            return math.inf
    return hist[0]


def drift_check(tau: float = 1e-2, steps: int = 300, h: float = 0.3) -> tuple[float, float, float]:
    """Euler rule (J̇ exact) on a smooth 2×5 J(t) from X_0 = J_0⁺: distances at the end.

    Returns (‖X − J_0ᵀ(J J_0ᵀ)⁻¹‖, ‖X − J⁺‖, ‖J X − I‖), all Frobenius: the first at the model's error, the
    second of the order of how far J has turned (docs/theory.md#row-space-drift).
    """
    rng = np.random.default_rng(3)
    A, B = 2.0 * rng.standard_normal((2, 5)), rng.standard_normal((2, 5))
    J0 = A
    X = np.linalg.pinv(J0)
    for k in range(steps):
        t = k * tau
        J, Jd = A + B * np.sin(t), B * np.cos(t)
        X = X - tau * X @ Jd @ X - h * (X @ J @ X - X)
    J = A + B * np.sin(steps * tau)
    oblique = J0.T @ np.linalg.inv(J @ J0.T)
    return (
        float(np.linalg.norm(X - oblique)),
        float(np.linalg.norm(X - np.linalg.pinv(J))),
        float(np.linalg.norm(J @ X - np.eye(2))),
    )


def sbp_settling_bound(r: float = 0.5) -> float:
    """γ·T for ė = −γ ½(|e|^r + |e|^{1/r}) sgn e from e(0) → ∞: 2 ∫_0^∞ de / (e^r + e^{1/r})."""
    from scipy.integrate import quad

    val, _ = quad(lambda e: 2.0 / (e**r + e ** (1.0 / r)), 0.0, np.inf, limit=200)
    return float(val)


def main() -> None:
    """Print the table of docs/theory.md#stable-step-sizes and the other checked numbers."""
    print("| formula | s | sum c | consistency | q | zero-stable roots (h = 0) | stable h | best h (radius) |")
    print("|---|---|---|---|---|---|---|---|")
    for name, c in FORMULAS.items():
        s = len(c)
        total = sum(c)
        cons = sum(cj * (1 - j) for j, cj in enumerate(c))
        roots0 = np.roots([float(x) for x in c])
        others = sorted(abs(r) for r in roots0 if abs(r - 1) > 1e-9)
        rootinfo = f"max |z| {max(others):.3f}" if others else "only z = 1"
        interval = stable_interval(c)
        if interval is None:
            iv, best = "none", "—"
        else:
            iv = f"0 < h < {interval[1]:.4f}"
            bh, br = best_h(c, interval)
            best = f"{bh:.3f} ({br:.3f})"
        print(f"| {name} | {s} | {total} | {cons} | {order(c)} | {rootinfo} | {iv} | {best} |")
    print()
    for q, d in BACKWARD.items():
        print(f"backward difference of order {q}: {[str(x) for x in d]} -> measured order {backward_order(d)}")
    print()
    taylor = FORMULAS["taylor (4-instant, a = 1/2)"]
    print("Taylor rule 2z^3 - (3 - 2h) z^2 + 2z - 1 at h = 1: roots", np.round(np.roots(2 * char_poly(taylor, 1.0)), 6))
    for h in (0.1, 0.24, 0.3, 2 / 3, 0.99, 1.01):
        print(f"  spectral radius at h = {h:.3g}: {radius(char_poly(taylor, h)):.4f}")
    print("zead5 bound (sqrt(17) - 3)/4 =", (math.sqrt(17) - 3) / 4)
    print()
    for name, h in (("taylor (4-instant, a = 1/2)", 0.1), ("taylor (4-instant, a = 1/2)", 0.3), ("euler", 0.3)):
        print(f"integration-enhanced {name} at h = {h}: 0 < h2 < {h2_limit(FORMULAS[name], h):.4f}")
    print()
    d_obl, d_pinv, res = drift_check()
    print(f"row-space drift (Euler rule, smooth J, 300 steps of 1e-2): |X - J0^T (J J0^T)^-1| = {d_obl:.2e}, ", end="")
    print(f"|X - J^+| = {d_pinv:.2e}, |J X - I| = {res:.2e}")
    euler = FORMULAS["euler"]
    taylor = FORMULAS["taylor (4-instant, a = 1/2)"]
    h, c, slope = 0.3, 1e-3, 1e-6
    plain, enhanced = simulate_scalar(euler, h, noise=c), simulate_scalar(euler, h, 0.1, noise=c)
    print(f"constant noise {c} (times tau), Euler rule, h = {h}: steady e = {plain:.4e} (predicted c/h = {c / h:.4e})")
    print(f"  the same with h2 = 0.1: {enhanced:.2e}")
    linear = simulate_scalar(euler, h, 0.1, b=slope)
    print(f"linear noise {slope} k, Euler, h2 = 0.1: e -> {linear:.4e} (predicted b/h2 = {slope / 0.1:.4e})")
    edge = h2_limit(taylor, 0.1)
    print(
        f"Taylor h = 0.1: e after 20000 steps at h2 = 0.98 edge: {simulate_scalar(taylor, 0.1, 0.98 * edge):.2e}, "
        f"at 1.02 edge: {simulate_scalar(taylor, 0.1, 1.02 * edge):.2e}"
    )
    print()
    print(f"sign-bi-power r = 1/2: gamma * settling time < {sbp_settling_bound(0.5):.4f} for any e(0)")
    print()
    taus = (1e-2, 5e-3, 2.5e-3)
    print(f"max steady-state ||J X - I|| on a smooth 2x5 J(t), J-dot exact, tau = {taus}:")
    for name, c in FORMULAS.items():
        iv = stable_interval(c)
        h = min(0.3, 0.5 * iv[1]) if iv else 0.1
        res = residual_slopes(c, h, taus)
        slope = np.polyfit(np.log(taus), np.log(res), 1)[0]
        print(f"  {name:28s} h = {h:.3g}: " + ", ".join(f"{r:.2e}" for r in res) + f"; slope {slope:.2f}")
    print()
    # the 4-instant family c = [1/2 + a, -3a, 3a - 1/2, -a]
    print("4-instant family c = [1/2 + a, -3a, 3a - 1/2, -a]:")
    for a in (Frac(1, 8), Frac(1, 4), Frac(1, 3), Frac(1, 2), Frac(3, 4)):
        c = [Frac(1, 2) + a, -3 * a, 3 * a - Frac(1, 2), -a]
        iv = stable_interval(c)
        print(f"  a = {a}: q = {order(c)}, stable h: {'none' if iv is None else f'0 < h < {iv[1]:.4f}'}")


if __name__ == "__main__":
    main()
