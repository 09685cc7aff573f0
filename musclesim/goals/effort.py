"""Muscle effort: the sum of activations (or excitations) to a power, optionally
volume-weighted.

    L = legs * sum_i w_i s_i^p,   s = a (activation states) or u (excitations, the controls),

dimensionless, with w_i = 1, or with ``volume_weighted`` w_i = n V_i / sum_j V_j (weights of
mean 1, so that both forms have the same scale) and V_i = (F0_i / sigma) lM0_i the fibre volume
(PCSA x optimal fibre length, sigma = 0.25 MPa as in :mod:`musclesim.goals.metabolic`).

Sources: the power-law family of criteria goes back to Crowninshield & Brand (1981, J Biomech
14:793-801: the sum of muscle stresses cubed, p = 3); the squared form (p = 2) is the common
"minimum effort"; volume-weighted activation powers are compared for gait by Ackermann & van
den Bogert (2010, J Biomech 43:1055-1060).

An integer p uses s**p; another p uses |s|^p (a kink at s = 0 for p < 2 that excitations at
their bound 0 sit on; p >= 2 keeps the expression C1, p > 2 C2). The sum counts both legs
(:mod:`musclesim.goals.base`).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from ..errors import MusclesimError, closest
from ..model.backend import NP
from .base import Goal, as_input, finite_positive, muscle_sum, take
from .metabolic import SPECIFIC_TENSION

SIGNALS = ("activation", "excitation")


def fibre_volumes(model: Any, specific_tension: float = SPECIFIC_TENSION) -> np.ndarray:
    """V_i = F0_i / sigma * lM0_i [m^3], per muscle of one leg."""
    p = model.muscles
    return np.asarray(p.F0 / specific_tension * p.lM0, dtype=float)


class Effort(Goal):
    """legs * sum_i w_i s_i^p with s the activations or the excitations (module docstring).

    Parameters
    ----------
    model : Model
    signal : "activation" (the states a) or "excitation" (the controls u)
    exponent : p > 0 (2 or 3 usual)
    volume_weighted : weights n V_i / sum V instead of 1
    """

    unit = "-"

    def __init__(self, model: Any, *, signal: str = "activation", exponent: float = 2.0,
                 volume_weighted: bool = False) -> None:
        super().__init__(model)
        if signal not in SIGNALS:
            hint = closest(str(signal), SIGNALS)
            raise MusclesimError(f"Effort: unknown signal '{signal}' ({hint}); valid: "
                                 + ", ".join(SIGNALS))
        p = finite_positive(exponent)
        if p is None:
            raise MusclesimError(f"Effort: exponent p must be a finite number > 0, got "
                                 f"{exponent!r}; valid: p > 0, e.g. 2 or 3")
        self.signal, self.exponent = signal, p
        self.volume_weighted = bool(volume_weighted)
        n = model.n_muscles
        V = fibre_volumes(model)
        self.weights = n * V / V.sum() if self.volume_weighted else np.ones(n)
        self.legs = model.legs
        sym = "a" if signal == "activation" else "u"
        self.name = f"effort[{'V*' if volume_weighted else ''}{sym}^{p:g}]"

    def _powers(self, s: Any, xp: Any) -> Any:
        p = self.exponent
        if p.is_integer():
            return s ** int(p)
        return xp.abs(s) ** p

    def muscle_rates(self, t: Any, x: Any, u: Any, xp: Any = NP) -> Any:
        """w_i s_i^p per muscle of one leg."""
        del t
        if self.signal == "activation":
            s = take(as_input(x, xp), self.model.slices["activation"], xp)
        else:
            s = as_input(u, xp)
        return self.weights * self._powers(s, xp)

    def rate(self, t: Any, x: Any, u: Any, xp: Any = NP) -> Any:
        """legs * sum_i w_i s_i^p [-]."""
        return self.legs * muscle_sum(self.muscle_rates(t, x, u, xp), xp)

    def parts(self, t: Any, x: Any, u: Any) -> dict[str, np.ndarray]:
        """``{"total": legs * w_i s_i^p}`` per muscle (both legs)."""
        return {"total": self.legs * np.asarray(self.muscle_rates(t, x, u, NP), dtype=float)}
