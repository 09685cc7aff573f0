"""The rate of change of muscle force, squared and normalised:

    L = legs * sum_i ((dF_T,i/dt) / F0_i)^2     [1/s^2],

the criterion on the time derivative of muscle force of Pandy, Garner & Anderson (1995, J
Biomech Eng 117:15-26). Tendon force is a state of the model, so dF_T/dt is the model's own state
derivative, Eq. 30 (:func:`musclesim.model.musculotendon.tendon_force_rate`, the "tendon_force"
slice of ``Model.rhs``), not recomputed. It does not depend on the excitations.

With ``smoothing=factor`` the rate is the smoothed Eq. 30 of ``model.smoothed(factor)``.
The sum counts both legs (:mod:`musclesim.goals.base`).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from ..model.backend import NP
from ..model.musculotendon import tendon_force_rate
from .base import Goal, as_input, muscle_sum, path_state


class ForceRate(Goal):
    """legs * sum_i (dF_T,i/dt / F0_i)^2 [1/s^2] (module docstring)."""

    name = "force_rate"
    unit = "1/s^2"

    def __init__(self, model: Any, *, smoothing: float | None = None) -> None:
        super().__init__(model, smoothing=smoothing)
        self.legs = model.legs

    def muscle_rates(self, t: Any, x: Any, u: Any, xp: Any = NP) -> Any:
        """(dF_T/dt / F0)^2 per muscle of one leg [1/s^2]."""
        del t, u
        a, F, l_mt, v_mt, _ = path_state(self.model, as_input(x, xp), xp)
        p = self.model.muscles
        dF = tendon_force_rate(F, l_mt, v_mt, a, p, xp)
        return (dF / p.F0) ** 2

    def rate(self, t: Any, x: Any, u: Any, xp: Any = NP) -> Any:
        """legs * sum_i (dF_T,i/dt / F0_i)^2 [1/s^2]."""
        return self.legs * muscle_sum(self.muscle_rates(t, x, u, xp), xp)

    def parts(self, t: Any, x: Any, u: Any) -> dict[str, np.ndarray]:
        """``{"total": ...}`` per muscle (both legs)."""
        return {"total": self.legs * np.asarray(self.muscle_rates(t, x, u, NP), dtype=float)}
