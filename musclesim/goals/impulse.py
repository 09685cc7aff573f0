"""Muscle-force impulse: the integrand of the minimum-impulse criterion of Pandy, Garner &
Anderson (1995, J Biomech Eng 117:15-26),

    L = legs * sum_i max(F_T,i, 0)            [N]   (normalised=False), or
    L = legs * sum_i max(F_T,i, 0) / F0_i     [-]   (normalised=True),

so that int L dt is the total muscle-force impulse (N s, or s). The force is the one the tendon
transmits: a slack tendon's state can overshoot slightly below 0 and pushes nothing
(assets/README.md §4, ``Model.muscle_torques``); with ``smoothing=factor`` the max is the
model's own smoothed slack-tendon relu (width factor x
:data:`~musclesim.model.musculotendon.TENDON_FORCE_WIDTH` F0). Both legs count
(:mod:`musclesim.goals.base`).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from ..model.backend import NP
from ..model.musculotendon import TENDON_FORCE_WIDTH
from .base import Goal, as_input, muscle_sum, take


class ForceImpulse(Goal):
    """legs * sum_i max(F_T,i, 0) [N], or / F0_i with ``normalised`` [-] (module docstring)."""

    def __init__(self, model: Any, *, normalised: bool = False,
                 smoothing: float | None = None) -> None:
        super().__init__(model, smoothing=smoothing)
        self.normalised = bool(normalised)
        self.legs = model.legs
        self.unit = "-" if self.normalised else "N"
        self.name = "impulse[F/F0]" if self.normalised else "impulse[F]"

    def muscle_rates(self, t: Any, x: Any, u: Any, xp: Any = NP) -> Any:
        """max(F_T, 0) (or / F0) per muscle of one leg."""
        del t, u
        F0 = self.model.muscles.F0
        F = take(as_input(x, xp), self.model.slices["tendon_force"], xp)
        F_pos = xp.relu(F, TENDON_FORCE_WIDTH * F0)
        return F_pos / F0 if self.normalised else F_pos

    def rate(self, t: Any, x: Any, u: Any, xp: Any = NP) -> Any:
        """legs * sum_i max(F_T,i, 0) [N] (or normalised [-])."""
        return self.legs * muscle_sum(self.muscle_rates(t, x, u, xp), xp)

    def parts(self, t: Any, x: Any, u: Any) -> dict[str, np.ndarray]:
        """``{"total": ...}`` per muscle (both legs)."""
        return {"total": self.legs * np.asarray(self.muscle_rates(t, x, u, NP), dtype=float)}
