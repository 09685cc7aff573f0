"""Muscle excitation-activation dynamics, Eqs. 31 and 32 of Pandy, Anderson & Hull (1992).

Eq. 31 (bang-bang optimal control; printed with a stray second derivative 'a-double-dot',
but it is first order, as the text and Eq. 32 make clear)::

    da/dt = (1 - a) u / tau_rise + (a_min - a)(1 - u) / tau_fall

Eq. 32 (parameter optimisation; nonlinear in u)::

    da/dt = (u - a) u / tau_rise + [u - (a - a_min) - (u - a) u] / tau_fall

tau_rise = 20 ms, tau_fall = 200 ms (paper, after Eq. 32); a_min = 0.02 (assets/README.md §4).

Eq. 32 taken literally has the steady state a_ss(u) = u + a_min / (1 + u (tau_fall/tau_rise - 1)),
so a_ss(1) = 1 + a_min tau_rise / tau_fall = 1.002: activation may exceed 1 slightly. We do not
clip it (assets/README.md §4: "Do not clip it silently").
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Literal

import numpy as np

from musclesim.model.backend import NP

TAU_RISE = 0.02
"""Activation rise time constant [s] (Pandy et al. 1992, after Eq. 32)."""
TAU_FALL = 0.2
"""Activation decay time constant [s] (Pandy et al. 1992, after Eq. 32)."""
A_MIN = 0.02
"""Lower bound of activation a_min [-] (assets/README.md §4)."""


def eq32_rate(
    a: Any,
    u: Any,
    tau_rise: float = TAU_RISE,
    tau_fall: float = TAU_FALL,
    a_min: float = A_MIN,
    xp: Any = NP,
) -> Any:
    """Activation rate da/dt [1/s] by Eq. 32 (Pandy, Anderson & Hull 1992).

    da/dt = (u - a) u / tau_rise + [u - (a - a_min) - (u - a) u] / tau_fall.
    ``xp`` is unused (the formula needs only + - * /) and kept for a uniform signature.
    """
    del xp
    return (u - a) * u / tau_rise + (u - (a - a_min) - (u - a) * u) / tau_fall


def eq31_rate(
    a: Any,
    u: Any,
    tau_rise: float = TAU_RISE,
    tau_fall: float = TAU_FALL,
    a_min: float = A_MIN,
    xp: Any = NP,
) -> Any:
    """Activation rate da/dt [1/s] by Eq. 31 (Pandy, Anderson & Hull 1992), first order.

    da/dt = (1 - a) u / tau_rise + (a_min - a)(1 - u) / tau_fall. (The paper prints the left
    side as a second derivative; that is a typo.)
    """
    del xp
    return (1.0 - a) * u / tau_rise + (a_min - a) * (1.0 - u) / tau_fall


def eq32_steady_state(
    u: Any, tau_rise: float = TAU_RISE, tau_fall: float = TAU_FALL, a_min: float = A_MIN
) -> Any:
    """Steady state of Eq. 32: a_ss(u) = u + a_min / (1 + u (tau_fall/tau_rise - 1)).

    a_ss(0) = a_min, a_ss(1) = 1 + a_min tau_rise / tau_fall (1.002 by default; not clipped).
    """
    return u + a_min / (1.0 + u * (tau_fall / tau_rise - 1.0))


def eq31_steady_state(
    u: Any, tau_rise: float = TAU_RISE, tau_fall: float = TAU_FALL, a_min: float = A_MIN
) -> Any:
    """Steady state of Eq. 31, from da/dt = 0 (linear in a):

    a_ss(u) = (u tau_fall + a_min (1 - u) tau_rise) / (u tau_fall + (1 - u) tau_rise),

    i.e. a_ss = a_min + (1 - a_min) u / (u + (1 - u) tau_rise / tau_fall); a_ss(0) = a_min,
    a_ss(1) = 1.
    """
    return (u * tau_fall + a_min * (1.0 - u) * tau_rise) / (u * tau_fall + (1.0 - u) * tau_rise)


def excitation_for_activation(
    a: Any, tau_rise: float = TAU_RISE, tau_fall: float = TAU_FALL, a_min: float = A_MIN
) -> np.ndarray:
    """Excitation u that holds activation ``a`` at steady state under Eq. 32 (numpy).

    Inverts a = u + a_min / (1 + k u), k = tau_fall/tau_rise - 1, i.e. the quadratic
    k u^2 + (1 - a k) u + (a_min - a) = 0, taking the root that is 0 at a = a_min (written in
    the cancellation-free form u = 2 (a - a_min) / (b + sqrt(b^2 + 4 k (a - a_min))),
    b = 1 - a k). Example: a = 0.05 needs u = 0.03477 (assets/README.md §7).

    Raises
    ------
    ValueError
        If ``a`` is outside [a_ss(0), a_ss(1)] = [a_min, 1 + a_min tau_rise/tau_fall], where no
        excitation in [0, 1] (Eq. 34) holds it.
    """
    a = np.asarray(a, dtype=float)
    lo = float(eq32_steady_state(0.0, tau_rise, tau_fall, a_min))
    hi = float(eq32_steady_state(1.0, tau_rise, tau_fall, a_min))
    eps = 1e-12
    if np.any((a < lo - eps) | (a > hi + eps)) or not np.all(np.isfinite(a)):
        raise ValueError(
            f"activation {a} cannot be held by an excitation in [0, 1]: steady states of "
            f"Eq. 32 span [{lo}, {hi}]"
        )
    k = tau_fall / tau_rise - 1.0
    b = 1.0 - a * k
    excess = a - a_min
    u = 2.0 * excess / (b + np.sqrt(b * b + 4.0 * k * excess))
    return np.clip(u, 0.0, 1.0)


def eq31_excitation_for_activation(
    a: Any, tau_rise: float = TAU_RISE, tau_fall: float = TAU_FALL, a_min: float = A_MIN
) -> np.ndarray:
    """Excitation u that holds activation ``a`` at steady state under Eq. 31 (numpy).

    Inverts :func:`eq31_steady_state`:
    u = tau_rise (a - a_min) / (tau_fall (1 - a) + tau_rise (a - a_min)).

    Raises
    ------
    ValueError
        If ``a`` is outside [a_min, 1].
    """
    a = np.asarray(a, dtype=float)
    eps = 1e-12
    if np.any((a < a_min - eps) | (a > 1.0 + eps)) or not np.all(np.isfinite(a)):
        raise ValueError(
            f"activation {a} cannot be held by an excitation in [0, 1]: steady states of "
            f"Eq. 31 span [{a_min}, 1]"
        )
    excess = a - a_min
    u = tau_rise * excess / (tau_fall * (1.0 - a) + tau_rise * excess)
    return np.clip(u, 0.0, 1.0)


@dataclass(frozen=True)
class ActivationDynamics:
    """Excitation-activation dynamics by Eq. 31 or Eq. 32 (Pandy, Anderson & Hull 1992).

    Attributes
    ----------
    equation : "eq31" or "eq32"
    tau_rise : rise time constant [s] (20 ms)
    tau_fall : decay time constant [s] (200 ms)
    a_min : lower bound of activation [-] (0.02)
    """

    equation: Literal["eq31", "eq32"] = "eq32"
    tau_rise: float = TAU_RISE
    tau_fall: float = TAU_FALL
    a_min: float = A_MIN

    def __post_init__(self) -> None:
        if self.equation not in ("eq31", "eq32"):
            raise ValueError(f"ActivationDynamics: equation '{self.equation}'; valid: eq31, eq32")
        for name in ("tau_rise", "tau_fall"):
            value = getattr(self, name)
            if not (np.isfinite(value) and value > 0.0):
                raise ValueError(f"ActivationDynamics: {name} = {value} must be positive")
        if not (np.isfinite(self.a_min) and 0.0 <= self.a_min < 1.0):
            raise ValueError(f"ActivationDynamics: a_min = {self.a_min} must be in [0, 1)")

    def rate(self, a: Any, u: Any, xp: Any = NP) -> Any:
        """da/dt [1/s] by the selected equation (Eq. 31 or Eq. 32)."""
        fn = eq31_rate if self.equation == "eq31" else eq32_rate
        return fn(a, u, self.tau_rise, self.tau_fall, self.a_min, xp)

    def steady_state(self, u: Any) -> Any:
        """Activation at which the rate vanishes for constant excitation u."""
        fn = eq31_steady_state if self.equation == "eq31" else eq32_steady_state
        return fn(u, self.tau_rise, self.tau_fall, self.a_min)

    def excitation_for(self, a: Any) -> np.ndarray:
        """Excitation in [0, 1] holding activation ``a`` in steady state (ValueError if none)."""
        fn = (
            eq31_excitation_for_activation
            if self.equation == "eq31"
            else (excitation_for_activation)
        )
        return fn(a, self.tau_rise, self.tau_fall, self.a_min)
