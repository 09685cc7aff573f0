"""The maximum-height countermovement jump (paper Eqs. 33–35) as an optimal control problem.

Problem (Pandy, Anderson & Hull 1992, 'Optimal Control Problem'):

* dynamics Eqs. 29–30 with excitation dynamics Eq. 32 (or Eq. 31 for the bang-bang comparator),
  from the static standing state;
* maximise the height the COM reaches, J = Y_c(t_f) + Ẏ_c(t_f)²/(2g) (Eq. 33), i.e. minimise −J;
* controls 0 ≤ u ≤ 1 (Eq. 34), w nodal points each plus the free final time t_f (Eq. 24);
* terminal constraint F_v(t_f) = 0: lift-off (Eq. 35), in body weights;
* path constraints during ground contact: F_v ≥ 0 (the ground cannot pull) and no joint
  hyperextension, q_knee ≤ 0 and q_hip ≥ 0 (Fig. 1, step 6; default-model.md §9).

The dynamics, cost and constraints are written on the model's casadi twin, so the shooting map
is compiled and differentiated exactly; integration is fixed-step Rosenbrock-W (semi-implicit on
the stiff tendon states, :mod:`musclesim.ocp.rosenbrock`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..model.model import Model, load_model
from ..ocp import FreeFinalTime, ParameterOptimization, Problem
from ..ocp.rosenbrock import RosenbrockW2

#: Uniaxial extensors whose activation order the paper reports (proximal to distal).
UNIAXIAL_EXTENSORS = ("GMAX", "VAS", "SOL")


@dataclass(frozen=True)
class CMJ:
    """The jump problem with the pieces that built it (model, standing state, names)."""

    model: Model
    problem: Problem
    x0: np.ndarray
    standing_com_height: float

    @property
    def body_weight(self) -> float:
        return self.model.body_weight


def build_problem(model: Model | None = None, *, tf_bounds: tuple[float, float] = (0.3, 2.0),
                  tf_guess: float = 1.0, hyperextension: bool = True) -> CMJ:
    """Pose the countermovement jump (Eqs. 33–35) on ``model`` (the shipped jumper by default)."""
    import casadi as ca

    model = load_model() if model is None else model
    S = model.symbolic
    x0 = model.standing_state()
    g = model.description.gravity
    bw = model.body_weight
    ik = model.state_index("q/" + model.description.joints["knee"])
    ih = model.state_index("q/" + model.description.joints["hip"])

    def dynamics(t, x, u):
        return S.rhs(x, u)

    def terminal_cost(tf, xf):  # −J of Eq. 33 (m)
        pos, vel = S.com(xf)
        return -(pos[1] + vel[1] ** 2 / (2.0 * g))

    def terminal_equality(tf, xf):  # Eq. 35: F_v(t_f) = 0, in body weights
        return S.grf(xf)[1] / bw

    def path(t, x):  # ≤ 0 during contact
        rows = [-S.grf(x)[1] / bw]
        if hyperextension:
            rows += [x[ik], -x[ih]]
        return ca.vertcat(*rows)

    com0 = float(model.center_of_mass(x0)[0][1])
    lo, up = tf_bounds
    problem = Problem(
        dynamics=dynamics, x0=x0, state_names=model.state_names,
        control_names=model.control_names,
        final_time=FreeFinalTime(lower=lo, upper=up, guess=min(max(tf_guess, lo), up)),
        terminal_cost=terminal_cost, terminal_equality=terminal_equality,
        path_state_inequality=path, control_bounds=(np.zeros(model.nu), np.ones(model.nu)),
        backend="casadi", name="countermovement jump")
    return CMJ(model=model, problem=problem, x0=x0, standing_com_height=com0)


def rosenbrock_scheme(model: Model) -> RosenbrockW2:
    """The semi-implicit fixed-step scheme on the model's stiff diagonal.

    The shooting appends integral states (cost, Eqs. 7 and 13) after the model's states; they
    are not stiff and get a zero diagonal.
    """
    import casadi as ca

    S = model.symbolic
    nx = model.nx

    def diagonal(t, x, u):
        d = S.stiff_diagonal(x[:nx], u)
        extra = x.shape[0] - nx
        return ca.vertcat(d, ca.DM.zeros(extra, x.shape[1])) if extra else d

    return RosenbrockW2(diagonal=diagonal)


def method(model: Model, *, nodes: int = 21, steps: int = 2000, gradient: str = "exact",
           nlp: str = "slsqp", max_iter: int = 300, checkpoint=None, resume: bool = False,
           verbose: bool = True, executor=None, tol: float = 1e-8) -> ParameterOptimization:
    """The paper's method (Fig. 1) with the settings the jump needs.

    ``steps`` fixed Rosenbrock-W steps over [0, t_f] (2000 ≈ 0.5 ms at t_f = 1 s); path constraints
    in the integral form of Eqs. 12–15.
    """
    return ParameterOptimization(
        nodes=nodes, steps=steps, scheme=rosenbrock_scheme(model), gradient=gradient, nlp=nlp,
        path_constraints="integral", max_iter=max_iter, checkpoint=checkpoint, resume=resume,
        verbose=verbose, executor=executor, tol=tol)


def countermovement_profile(model: Model, *, onset: dict[str, float] | None = None,
                            level: dict[str, float] | None = None, ramp: float = 0.04):
    """A simple coordinated excitation pattern in absolute time (initial guesses).

    Every muscle is off (u = 0) until its onset time, then ramps (over ``ramp`` s) to its level:
    the relaxed start lets the body sink (the countermovement), and the extensors switch on from
    proximal to distal (the order the paper reports). The defaults are *our choice*, picked from a
    coarse grid of onset times and levels (20 cm jump, lift-off at 0.5 s, hip 1° past neutral); the optimiser does the rest.
    """
    names = model.muscle_names
    on = {"GMAX": 0.30, "HAMS": 0.30, "VAS": 0.30, "RF": 0.35, "GAS": 0.35, "SOL": 0.35,
          "OPF": 0.35, "TA": 10.0}
    lv = {"GMAX": 1.0, "HAMS": 0.2, "VAS": 1.0, "RF": 0.3, "GAS": 0.8, "SOL": 1.0, "OPF": 1.0,
          "TA": 0.0}
    on.update(onset or {})
    lv.update(level or {})
    t_on = np.array([on.get(n, 10.0) for n in names])
    u_hi = np.array([lv.get(n, 0.0) for n in names])

    def profile(t: float) -> np.ndarray:
        return u_hi * np.clip((t - t_on) / ramp, 0.0, 1.0)

    return profile


def liftoff_guess(model: Model, profile, *, nodes: int = 21, dt: float = 5e-4,
                  t_max: float = 2.0) -> np.ndarray:
    """z0 = [nodal values, t_f] from an absolute-time profile, with t_f at its lift-off.

    The profile is simulated from the standing state until F_v first reaches 0 (Eq. 35); the
    nodes sample it at τ_j t_lo. The guess then (nearly) meets the terminal constraint and
    F_v ≥ 0, which the shooting problem otherwise has to find first.
    """
    from ..errors import MusclesimError
    from ..simulate import simulate

    x0 = model.standing_state()
    traj = simulate(model, x0, profile, t_max, dt=dt)
    if "liftoff" not in traj.events:
        raise MusclesimError(f"the guess profile does not leave the ground within {t_max} s")
    t_lo = traj.events["liftoff"]
    tau = np.linspace(0.0, 1.0, nodes)
    U = np.array([profile(tj * t_lo) for tj in tau])  # (nodes, nu)
    return np.concatenate([U.T.ravel(), [t_lo]])
