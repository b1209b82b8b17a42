"""The ZD options of the discrete models: activation, integral term, noise.

See ``docs/theory.md#noise-and-activations``.

With E_k the model's error matrix, the linear design's h-term h E_k becomes

    h φ(E_k) + h₂ Σ_{i≤k} E_i − τ N_k

(activation φ, integration-enhanced term with gain h₂ = λτ², additive noise N in the dynamics
Ė = −γ φ(E) − λ∫E + N). For the chapter's models and the ZeaD family E_k is the right-inverse
residual R_k = J_k X_k − I (m×m), entering as X_k (…) since X J X − X = X R: the linear model is
unchanged, R obeys Ṙ ≈ −γ φ(R) − λ∫R + N near R = 0 and X keeps its column space. For ``zd-mp``
E_k = X_k J_k J_kᵀ − J_kᵀ (n×m).

Checks, from the model's formula (:mod:`zdpin.solvers.formulas`): near E = 0 the discrete model
takes the step h φ'(0), which must lie in its stable interval of h; h₂ must lie in the interval
computed from (z − 1)(P(z) + h φ'(0) z^{s−2}) + h₂ z^{s−1}, and is refused outside it.
"""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass

from zdpin.activations import LINEAR, Activation, parse_activation
from zdpin.checks import check_nonneg
from zdpin.errors import ConfigError, ZdpinWarning
from zdpin.noise import Noise, parse_noise
from zdpin.solvers.formulas import ZeaDFormula

__all__ = ["ZDOptions", "check_zd_options", "zd_options"]


@dataclass(frozen=True)
class ZDOptions:
    """Activation, integral gain and noise of a ZD model.

    Attributes:
        activation: φ (linear: the plain model).
        integral: h₂ = λτ² ≥ 0 of the running-sum term (0: off).
        noise: The additive noise N(t) in the dynamics, or None.
    """

    activation: Activation = LINEAR
    integral: float = 0.0
    noise: Noise | None = None

    @property
    def plain(self) -> bool:
        """Linear, no integral, no noise: the model's own fast update applies."""
        return self.activation.is_linear and self.integral == 0.0 and self.noise is None


def zd_options(
    activation: str | Activation | None = None,
    integral: float | None = None,
    noise: str | Noise | None = None,
) -> ZDOptions:
    """Parse and validate the ZD options (``"power:3"``, ``0.05``, ``"constant:0.5"`` …).

    Raises:
        ConfigError: A value outside its range (h₂ must be finite and ≥ 0).
        UnknownNameError: An unknown activation or noise kind.
    """
    h2 = 0.0 if integral is None else check_nonneg("integral (h2)", integral)
    return ZDOptions(parse_activation(activation), h2, parse_noise(noise))


def check_zd_options(
    label: str, formula: ZeaDFormula, h: float, options: ZDOptions, *, refuse: bool, refuse_integral: bool = True
) -> None:
    """Check the options against the model's stability, from its formula.

    Args:
        label: The model's name, for messages.
        formula: The model's discretisation formula.
        h: Its step size.
        options: The options.
        refuse: Raise (ZeaD models) or warn (chapter models) when h φ'(0) leaves the stable interval.
        refuse_integral: Raise (default) or warn when h₂ leaves its stable interval.

    Raises:
        ConfigError: h φ'(0) outside the stable interval (with ``refuse``), or h₂ outside its
            stable interval, or an integral term with an activation that has no linear regime.

    Warns:
        ZdpinWarning: An activation with φ'(0) = 0 or ∞ (the model loses its order), or h φ'(0)
            outside the stable interval without ``refuse``.
    """
    act = options.activation
    slope = act.slope_at_zero
    linear_regime = 0.0 < slope < math.inf
    if not act.is_linear:
        if not linear_regime:
            warnings.warn(
                f"activation {act} has phi'(0) = {slope:g}: near E = 0 the discrete model '{label}' has no "
                "linear regime, so it loses its exponential convergence and its order in tau "
                "(it creeps for phi'(0) = 0, chatters for phi'(0) = inf)",
                ZdpinWarning,
                stacklevel=4,
            )
        else:
            lo, hi = formula.stable_h
            h_eff = h * slope
            if not lo < h_eff < hi:
                text = (
                    f"with activation {act}, h*phi'(0) = {h:g}*{slope:g} = {h_eff:g} is outside the stable "
                    f"interval {lo:g} < h < {hi:.4g} of solver '{label}'; use h < {hi / slope:.4g}"
                )
                if refuse:
                    raise ConfigError(text)
                warnings.warn(text, ZdpinWarning, stacklevel=4)
    if options.integral > 0.0:
        if not linear_regime:
            raise ConfigError(
                f"the integral term needs an activation with 0 < phi'(0) < inf; {act} has {slope:g}, "
                "so the stable range of h2 cannot be computed"
            )
        h_eff = h * slope
        if not formula.stable_h[0] < h_eff < formula.stable_h[1]:
            raise ConfigError(f"the integral term needs a stable h; solver '{label}' has h*phi'(0) = {h_eff:g}")
        _, hi2 = formula.integral_range(h_eff)
        if not options.integral < hi2:
            text = (
                f"integral h2={options.integral:g} is outside the stable interval 0 < h2 < {hi2:.4g} of "
                f"solver '{label}' at h = {h:g}" + ("" if act.is_linear else f" with activation {act}")
            )
            if refuse_integral:
                raise ConfigError(text)
            warnings.warn(text, ZdpinWarning, stacklevel=4)
