"""ROS2 with the exact Jacobian, solved through the model's block structure (no dense solve).

The scheme of :mod:`musclesim.integrate.rosenbrock` (two-stage ROS2, γ = 1 + 1/√2) is second order
for *any* W; its default W = I − γ h diag(min(D, 0)) keeps only the diagonal of the stiff states.
On the jumper the error is then dominated by what that diagonal leaves out: the stiff heel spring
(∂q̈/∂q, ∂q̈/∂q̇ on the contact hinge) and the tendon–skeleton coupling (∂q̈/∂F_T, ∂Ḟ_T/∂q̇). With
the exact Jacobian J = ∂f/∂x the same two stages are ~20× more accurate per step on the
countermovement jump (``benchmarks/run.py`` prints the comparison against Radau).

W = I − γ h J is never formed densely. With x = [q, q̇, a, F_T] the Jacobian has the pattern

    q̇ = v:        [0,    I,    0,   0  ]
    v̇ = q̈(q,v,F): [Jvq,  Jvv,  0,   JvF]
    ȧ(a, u):      [0,    0,    Da,  0  ]   Da, DF diagonal (each muscle's own state)
    Ḟ(q,v,a,F):   [JFq,  JFv,  JFa, DF ]   JFa diagonal

so W k = b reduces (c = γh) to ka = ba / (1 − c Da), an nq × nq system for kv,

    [I − c² Jvq − c Jvv − c² JvF (1 − c DF)⁻¹ (c JFq + JFv)] kv
        = bv + c Jvq bq + c JvF (1 − c DF)⁻¹ r,   r = bF + c JFa ka + c JFq bq,

then kq = bq + c kv and kF = (r + c (c JFq + JFv) kv) / (1 − c DF). The nq × nq matrix is inverted
once per step (symbolically, nq ≤ 14 here) and used by both stages. The map (x, u0, u1, h) → x⁺
is smooth wherever f is, and fixed-step, as finite differences need.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

from .rosenbrock import GAMMA
from .schemes import casadi_namespace


def structured_solver(J: Any, model, c: Any) -> Callable[[Any], Any]:
    """``b -> W⁻¹ b`` for W = I − c J, J = ∂f/∂y (SX) of the model's states y[:nx] followed by
    any number of appended states that nothing depends on (cost or path integrals, Eqs. 7, 13).
    """
    import casadi as ca

    s = model.slices
    sq, sv, sa, sF = s["q"], s["qdot"], s["activation"], s["tendon_force"]
    nq, nx = model.nq, model.nx
    Jvq, Jvv, JvF = J[sv, sq], J[sv, sv], J[sv, sF]
    JFq, JFv = J[sF, sq], J[sF, sv]
    JFa, DF, Da = ca.diag(J[sF, sa]), ca.diag(J[sF, sF]), ca.diag(J[sa, sa])
    Jex = J[nx:, :nx]  # appended states: their rows (their own columns are structurally zero)
    dF = 1.0 - c * DF
    da = 1.0 - c * Da
    Mv = c * JFq + JFv
    A = ca.SX.eye(nq) - c ** 2 * Jvq - c * Jvv - c ** 2 * (JvF @ (Mv / ca.repmat(dF, 1, nq)))
    A_inv = ca.solve(A, ca.SX.eye(nq))

    def solve_w(b: Any) -> Any:
        bq, bv, ba, bF = b[sq], b[sv], b[sa], b[sF]
        ka = ba / da
        r = bF + c * (JFa * ka) + c * (JFq @ bq)
        kv = A_inv @ (bv + c * (Jvq @ bq) + c * (JvF @ (r / dF)))
        kq = bq + c * kv
        kF = (r + c * (Mv @ kv)) / dF
        kx = ca.vertcat(kq, kv, ka, kF)
        if b.shape[0] == nx:
            return kx
        return ca.vertcat(kx, b[nx:] + c * (Jex @ kx))

    return solve_w


def exact_rosenbrock_step(model, *, hold_slack: bool = True, with_grf: bool = False) -> Any:
    """casadi Function ``(x, u0, u1, h) -> x⁺``: one ROS2 step with the exact Jacobian.

    ``hold_slack`` sets negative tendon forces to 0 after the step (as ``simulate`` does);
    ``with_grf`` adds a second output, the vertical ground force F_v of the start state x.
    """
    import casadi as ca

    S = model.symbolic
    sF = model.slices["tendon_force"]
    x = ca.SX.sym("x", model.nx)
    u0, u1 = ca.SX.sym("u0", model.nu), ca.SX.sym("u1", model.nu)
    h = ca.SX.sym("h")
    xn, f0 = ExactRosenbrockW2(model).step_and_rate(lambda t, x_, u_: S.rhs(x_, u_), 0.0, x,
                                                    [u0, u1], h, casadi_namespace())
    if hold_slack:
        xn = ca.vertcat(xn[: sF.start], ca.fmax(xn[sF], 0.0), xn[sF.stop:])
    if with_grf:  # F_v of the start state from the rate the step evaluated there
        fv = S.grf_from_accelerations(x, f0[model.slices["qdot"]])[1]
        return ca.Function("rosenbrock_exact_step", [x, u0, u1, h], [xn, fv],
                           ["x", "u0", "u1", "h"], ["x_next", "fv"], {"cse": True})
    return ca.Function("rosenbrock_exact_step", [x, u0, u1, h], [xn], ["x", "u0", "u1", "h"],
                       ["x_next"], {"cse": True})


@dataclass(frozen=True)
class ExactRosenbrockW2:
    """The exact-Jacobian ROS2 as a :class:`~musclesim.integrate.schemes.FixedStepScheme` (casadi
    backend): ``ParameterOptimization(scheme=ExactRosenbrockW2(model), ...)``.

    The shooting's augmented right-hand side (t_f f, then cost/path integrals) is differentiated
    symbolically inside the step, so the state passed in must be a casadi SX symbol, as in
    :class:`~musclesim.ocp.step_shooting.StepShooting`. No slack hold (the shooting map
    stays smooth).
    """

    model: Any
    name: str = "rosenbrock-exact-w2"
    stage_fractions: tuple[float, ...] = (0.0, 1.0)

    def step(self, f: Callable, t: Any, x: Any, u_stages: Sequence[Any], h: Any, xp: Any) -> Any:
        import casadi as ca

        if xp.name != "casadi" or not isinstance(x, ca.SX) or not x.is_symbolic():
            raise TypeError("ExactRosenbrockW2 needs the casadi backend (x an SX symbol)")
        return self.step_and_rate(f, t, x, u_stages, h, xp)[0]

    def step_and_rate(self, f: Callable, t: Any, x: Any, u_stages: Sequence[Any], h: Any,
                      xp: Any) -> tuple[Any, Any]:
        """(x⁺, f(t, x, u(t))), like :meth:`RosenbrockW2.step_and_rate`."""
        import casadi as ca

        u0, u1 = u_stages
        f0 = f(t, x, u0)
        solve_w = structured_solver(ca.jacobian(f0, x), self.model, GAMMA * h)
        k1 = solve_w(f0)
        k2 = solve_w(f(t + h, x + h * k1, u1) - 2.0 * k1)
        return x + (1.5 * h) * k1 + (0.5 * h) * k2, f0
