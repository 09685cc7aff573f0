"""A semi-implicit fixed-step scheme for stiff musculotendon states: two-stage Rosenbrock-W.

The tendon-force states of Eq. 30 are stiff at low activation (∂Ḟ_T/∂F_T ≈ −6000 s⁻¹ for GMAX
at a = 0.05, and far stiffer when a stretched inactive muscle needs f_V beyond the plateau of the
force–velocity curve, whose inverse grows exponentially); explicit RK4 then needs steps below
0.05 ms and still fails in fast eccentric phases. Each muscle's stiff term is scalar, so a
W-method whose matrix W = I − γ h D uses only the *diagonal* D of the Jacobian on the stiff
states costs an element-wise division, not a linear solve.

Scheme (ROS2 of Verwer, Spee, Blom & Hundsdorfer 1999, SIAM J. Sci. Comput. 20:1456, which is
second order for *any* W, so an approximate Jacobian keeps the order; γ = 1 + 1/√2):

    W k1 = f(t, x, u(t))
    W k2 = f(t + h, x + h k1, u(t + h)) − 2 k1
    x⁺  = x + (3/2) h k1 + (1/2) h k2,    W = I − γ h min(D, 0)

Only non-positive diagonal entries are used (``min(D, 0)``), so W is never singular and a locally
unstable entry is left explicit. The step is fixed and the map x, u ↦ x⁺ is smooth wherever f is,
as finite differences over the parameters need.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

GAMMA = 1.0 + 2.0 ** -0.5


@dataclass(frozen=True)
class RosenbrockW2:
    """Two-stage, second-order Rosenbrock-W step with a diagonal stiff Jacobian.

    ``diagonal(t, x, u)`` returns ∂fᵢ/∂xᵢ on the stiff states and 0 elsewhere, shaped like x,
    on the same backend as f (e.g. ``SymbolicModel.stiff_diagonal`` on casadi symbols).
    """

    diagonal: Callable[[Any, Any, Any], Any]
    name: str = "rosenbrock-w2"
    stage_fractions: tuple[float, ...] = (0.0, 1.0)

    def step(self, f: Callable, t: Any, x: Any, u_stages: Sequence[Any], h: Any, xp: Any) -> Any:
        return self.step_and_rate(f, t, x, u_stages, h, xp)[0]

    def step_and_rate(self, f: Callable, t: Any, x: Any, u_stages: Sequence[Any], h: Any,
                      xp: Any) -> tuple[Any, Any]:
        """(x⁺, f(t, x, u(t))): the step and the rate it evaluated at its start, for callers
        that need signals of x (e.g. accelerations) without evaluating f again."""
        u0, u1 = u_stages
        mod = xp.module
        d = self.diagonal(t, x, u0)
        d = mod.fmin(d, 0.0) if xp.name == "casadi" else mod.minimum(d, 0.0)
        w = 1.0 / (1.0 - GAMMA * h * d)
        f0 = f(t, x, u0)
        k1 = w * f0
        k2 = w * (f(t + h, x + h * k1, u1) - 2.0 * k1)
        return x + (1.5 * h) * k1 + (0.5 * h) * k2, f0
