"""Scaling of the variables, objective and constraints of the parameter optimisation.

Variables: ``zhat_i = z_i / D_i`` with ``D_i`` the half-range of the bounds when both are finite
(nodal values of a control bounded by [-0.8, 0.8] get D = 0.8, switching times D = 0.5), and
``max(1, |z0_i|)`` otherwise. A free final time always has finite bounds, so it gets half its
range too (t_f in [0.3, 2] s: D = 0.85 s): one unit of zhat moves t_f by about as much, relative
to its range, as it moves a nodal value across half of its range.

Objective: ``Jhat = J / max(1, |J(z0)|)``, which makes the NLP tolerance relative.

Constraints: row i is divided by ``max(1, ||dc_i/dzhat (z0)||_inf)`` so that a unit step in any
scaled variable changes no scaled constraint by more than about one; constraints are never
scaled up (a row whose gradient is small keeps its physical units).

With ``scaling=False`` all factors are one.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class Scaling:
    """z = D * zhat; Jhat = sJ * J; chat = sc * c."""

    D: np.ndarray
    sJ: float
    sc: np.ndarray

    @staticmethod
    def variables(lb: np.ndarray, ub: np.ndarray, z0: np.ndarray, enabled: bool) -> np.ndarray:
        """Variable scale factors D (see module docstring)."""
        if not enabled:
            return np.ones_like(z0)
        finite = np.isfinite(lb) & np.isfinite(ub)
        half = np.where(finite, 0.5 * (ub - lb), 0.0)
        D = np.where(finite & (half > 0), half, np.maximum(1.0, np.abs(z0)))
        return D.astype(float)

    @staticmethod
    def functions(J0: float, dc0: np.ndarray, enabled: bool) -> tuple[float, np.ndarray]:
        """Objective and constraint factors from J(z0) and dc/dzhat(z0) (nc, nz)."""
        nc = dc0.shape[0]
        if not enabled:
            return 1.0, np.ones(nc)
        sJ = 1.0 / max(1.0, abs(float(J0)))
        norms = np.max(np.abs(dc0), axis=1) if dc0.size else np.zeros(nc)
        sc = 1.0 / np.maximum(1.0, np.where(np.isfinite(norms), norms, 1.0))
        return sJ, sc
