"""The maximum-height countermovement jump (paper Eqs. 33–35) posed as a ``musclesim.ocp`` problem.

* dynamics Eqs. 29–30 with excitation dynamics Eq. 32 (or Eq. 31 for the bang-bang comparator),
  from the static standing state;
* the final time is the lift-off event: the first fall of F_v (in body weights, from the
  accelerations) through zero on the fixed grid over a horizon T (:class:`EventTime`; the paper's
  free t_f with F_v(t_f) = 0, Eq. 35, lets SQP put t_f past the first lift-off, where the foot
  model's dynamics mean nothing);
* maximise J = Y_c + max(Ẏ_c, 0)²/(2g) at the event (Eq. 33; the rise counts upward velocity
  only: a 'lift-off' while falling must not score the fall), i.e. minimise −J;
* controls 0 ≤ u ≤ 1 (Eq. 34);
* path constraints during contact (Eqs. 12–15, one integral of their summed squares): every joint
  inside the URDF's range (the paper's no-hyperextension are two of the range ends), foot
  friction |F_h| ≤ μ F_v, every fibre length inside 0.4–1.6 lM0 and the toe pushing the floor,
  not pulling it (F_v − heel force ≥ 0)
  (:meth:`musclesim.model.limits.ValidityLimits.rows`);
* at lift-off |F_h| ≤ 0.01 BW (a terminal inequality, Eq. 20: F_v = 0 there, so friction
  allows no fore-aft force).

:func:`build_paper_problem` is the literal formulation (free t_f, Eq. 35 as a terminal equality,
F_v ≥ 0 as a path constraint), kept for comparison.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from ...integrate.rosenbrock import RosenbrockW2
from ...model.model import Model, load_model
from ...ocp import Adjoint, EventTime, FreeFinalTime, ParameterOptimization, Problem

#: ε of the integral path constraint (Eqs. 12–15): 900 ∫ Σ max(g, 0)² dt ≤ ε (g in rad and BW).
PATH_EPSILON = 1e-4
#: A solution is feasible when its path integral exceeds ε by at most this (1 % of ε): SLSQP
#: stops with an active constraint a hair above its bound.
VIOLATION_TOL = 1e-2 * PATH_EPSILON
#: Fixed integration steps over the horizon: 4200 ≈ 0.24 ms at T = 1 s, where the Rosenbrock-W
#: scheme's jump-height error against Radau (rtol 1e-10) is ~4 mm on the guess profile
#: (15.8 mm at 0.5 ms, 42 mm at 1 ms; `benchmarks/` prints the study). Coarser grids let the
#: optimiser exploit integration error: a 1000-step optimum "jumped" 38 cm that re-integrates
#: at 4000 steps to a crash through the floor. 4200 is a multiple of 7, 20 and 5 intervals.
DEFAULT_STEPS = 4200
#: ``path_scale`` multiplies the path rows (angles in rad, forces in BW) before they enter the
#: quadratic integral: unscaled, a 0.9 BW pull for 1 ms adds only 8e-4 BW² s and the SQP merit
#: function trades it for height. *Our choice*: 30, so that the same violation counts 0.7.
PATH_SCALE = 30.0
#: |F_h| at lift-off (BW), a terminal constraint: where F_v falls to 0 the foot cannot push
#: fore-aft either (friction |F_h| ≤ μ F_v); without it the shooting optimum left the ground
#: with F_h = 0.047 BW, a friction ratio of 2–2.4 over its last 0.3 ms. *Our choice*: 0.01 BW,
#: what the audit allows (``musclesim.audit.LIFTOFF_FH_BW``).
LIFTOFF_FH_BW = 0.01


@dataclass(frozen=True)
class CMJ:
    """The jump problem with the pieces that built it (model, standing state)."""

    model: Model
    problem: Problem
    x0: np.ndarray
    standing_com_height: float

    @property
    def body_weight(self) -> float:
        return self.model.body_weight

    def with_horizon(self, horizon: float) -> CMJ:
        """The same jump on another horizon T (fixed, the last entry of z): the problem's
        functions are shared, so its compiled step map is too."""
        from dataclasses import replace

        ev = replace(self.problem.event, horizon=horizon, horizon_bounds=(horizon, horizon))
        return replace(self, problem=replace(self.problem, final_time=ev))


def build_problem(model: Model | None = None, *, horizon: float = 1.0,
                  path_scale: float = PATH_SCALE, x0: np.ndarray | None = None,
                  smoothing: float | None = None, fibre_lengths: bool = True,
                  liftoff_fore_aft: bool = True, toe: bool = True) -> CMJ:
    """Pose the countermovement jump (module docstring) on ``model`` (the shipped jumper by
    default); z = [nodal values muscle after muscle (Eq. 24), T] with T fixed at ``horizon``;
    ``x0``: another static initial state than standing (Eq. 2); ``smoothing``: None for the
    exact model, a factor for the smoothed twin (``Model.smoothed``) that collocation needs;
    ``fibre_lengths``, ``liftoff_fore_aft`` and ``toe``: whether the fibre-length rows, the
    |F_h(t_f)| terminal constraint and the toe row (F_v − heel force ≥ 0) are part of the
    problem (all are; the switches reproduce the earlier problem for the regression test
    against its reference values)."""
    import casadi as ca

    model = load_model() if model is None else model
    S = model.symbolic if smoothing is None else model.smoothed(smoothing)
    bw, nq = model.body_weight, model.nq
    g = model.description.gravity

    def dynamics(t, x, u):
        return S.rhs(x, u)

    def vertical_grf_bw(t, x, u, xdot):  # the event signal: F_v from the accelerations
        return S.grf_from_accelerations(x, xdot[nq:2 * nq])[1] / bw

    def height(t, x):  # −J of Eq. 33 (m)
        pos, vel = S.com(x)
        return -(pos[1] + ca.fmax(vel[1], 0) ** 2 / (2.0 * g))

    def validity(t, x, u):  # joint ranges, friction, fibre lengths and the toe row, ≤ 0
        return path_scale * S.validity_rows(x, u, fibres=fibre_lengths, toe=toe)

    def foot_at_liftoff(t, x):  # |F_h(t_f)| ≤ LIFTOFF_FH_BW: no sideways push without F_v
        fh = S.grf(x)[0] / bw
        return ca.vertcat(fh - LIFTOFF_FH_BW, -fh - LIFTOFF_FH_BW)

    x0 = model.standing_state() if x0 is None else np.asarray(x0, float)
    problem = Problem(
        dynamics=dynamics, x0=x0, state_names=model.state_names,
        control_names=model.control_names,
        final_time=EventTime(vertical_grf_bw, direction="falling", horizon=horizon,
                             horizon_bounds=(horizon, horizon), name="liftoff"),
        terminal_cost=height, terminal_inequality=foot_at_liftoff if liftoff_fore_aft else None,
        path_control_inequality=validity,
        control_bounds=(np.zeros(model.nu), np.ones(model.nu)), backend="casadi",
        name="countermovement jump")
    # jump heights are counted from standing, whatever the initial state
    com0 = float(model.center_of_mass(model.standing_state())[0][1])
    return CMJ(model=model, problem=problem, x0=x0, standing_com_height=com0)


_SCHEMES: dict[int, RosenbrockW2] = {}


def rosenbrock_scheme(model: Model) -> RosenbrockW2:
    """The semi-implicit fixed-step scheme on the model's stiff diagonal; the integral states
    the transcription appends (cost, Eqs. 7 and 13) are not stiff and get a zero diagonal.
    One object per model, so that every method built on it shares the compiled step map
    (its cache is keyed by the scheme)."""
    import weakref

    if id(model) not in _SCHEMES:
        _SCHEMES[id(model)] = _build_scheme(model)
        weakref.finalize(model, _SCHEMES.pop, id(model), None)
    return _SCHEMES[id(model)]


def _build_scheme(model: Model) -> RosenbrockW2:
    import casadi as ca

    S, nx = model.symbolic, model.nx

    def diagonal(t, x, u):
        d = S.stiff_diagonal(x[:nx], u)
        extra = x.shape[0] - nx
        return ca.vertcat(d, ca.DM.zeros(extra, x.shape[1])) if extra else d

    return RosenbrockW2(diagonal=diagonal)


#: SLSQP's stopping tolerance on J (m): 1 µm of jump height. Measured on four starts of
#: ``solve_cmj`` (the default and three perturbed, 2026-12-23, 2-core AVX2 EPYC): against 1e-7
#: the heights were 37.50/36.28/37.38/37.73 cm against 37.35/36.28/37.39/37.83 cm (each start's
#: local optimum moves by up to 0.15 cm either way, the mean by 0.01 cm) in 95 s of stages
#: against 135 s; 1e-5 stopped a jump that failed its audit.
SLSQP_TOL = 1e-6


def method(model: Model, *, nodes: int = 21, steps: int = DEFAULT_STEPS, gradient=None,
           parameterization: str = "linear", first_level="lower", max_iter: int = 300,
           checkpoint=None, resume: bool = False, verbose: bool = True,
           engine: str | None = None, tol: float = SLSQP_TOL) -> ParameterOptimization:
    """The method (Fig. 1) the jump is solved with: ``steps`` Rosenbrock-W steps, the path rows
    as one summed integral ≤ :data:`PATH_EPSILON`, SLSQP with ``tol`` on J in m (no scaling:
    the problem is posed in O(1) units; :data:`SLSQP_TOL`), exact gradients by reverse sweeps
    (``gradient``), the compiled engine when a C compiler is there."""
    from ...native.compiled import compilation_enabled
    from ...ocp.jit import have_compiler

    if engine is None:
        engine = "compiled" if have_compiler() and compilation_enabled() else "loop"
    return ParameterOptimization(
        nodes=nodes, steps=steps, scheme=rosenbrock_scheme(model),
        gradient=Adjoint() if gradient is None else gradient,
        parameterization=parameterization, first_level=first_level, engine=engine,
        path_constraints="summed", path_epsilon=PATH_EPSILON, max_iter=max_iter,
        checkpoint=checkpoint, resume=resume, verbose=verbose, tol=tol, scaling=False)


def build_paper_problem(model: Model | None = None, *, tf_bounds: tuple[float, float] = (0.3, 2.0),
                        tf_guess: float = 1.0, path_scale: float = PATH_SCALE,
                        x0: np.ndarray | None = None,
                        extra_path: Callable[[Any], Any] | None = None) -> CMJ:
    """The literal formulation: free t_f (Eq. 24), F_v(t_f) = 0 (Eq. 35), F_v ≥ 0, the joint
    ranges, friction and fibre lengths during contact as integral path constraints, and
    |F_h(t_f)| ≤ LIFTOFF_FH_BW: the lift-off as an explicit phase end, the form multiple
    shooting solves (:mod:`musclesim.ocp.multiple_shooting`). ``x0``: another static start
    (Eq. 2); ``extra_path(x)``: more state path rows (<= 0, already scaled), e.g. a squat
    jump's no-sinking row."""
    import casadi as ca

    base = build_problem(model, path_scale=path_scale, x0=x0)
    model = base.model
    S, bw = model.symbolic, model.body_weight

    def path(t, x):
        grf = S.grf(x)
        rows = [-grf[1] / bw, *model.limits.rows(x[:model.nq], grf, bw,
                                                 l_norm=S.fibre_lengths(x),
                                                 heel=S.heel_force(x))]
        out = path_scale * ca.vertcat(*rows)
        return out if extra_path is None else ca.vertcat(out, extra_path(x))

    lo, up = tf_bounds
    problem = Problem(
        dynamics=base.problem.dynamics, x0=base.x0, state_names=model.state_names,
        control_names=model.control_names,
        final_time=FreeFinalTime(lower=lo, upper=up, guess=min(max(tf_guess, lo), up)),
        terminal_cost=base.problem.terminal_cost,
        terminal_equality=lambda tf, xf: S.grf(xf)[1] / bw,
        terminal_inequality=base.problem.terminal_inequality, path_state_inequality=path,
        control_bounds=(np.zeros(model.nu), np.ones(model.nu)), backend="casadi",
        name="countermovement jump (paper)")
    return CMJ(model=model, problem=problem, x0=base.x0,
               standing_com_height=base.standing_com_height)


def countermovement_profile(model: Model, *, onset: dict[str, float] | None = None,
                            level: dict[str, float] | None = None, ramp: float = 0.04):
    """A simple coordinated excitation pattern in absolute time (initial guesses).

    Every muscle is off (u = 0) until its onset time, then ramps (over ``ramp`` s) to its level:
    the relaxed start lets the body sink (the countermovement), and the extensors switch on from
    proximal to distal (the order the paper reports). The defaults are *our choice*, picked from a
    coarse grid of onset times and levels (20 cm jump, lift-off at 0.5 s, hip 1° past
    neutral); the optimiser does the rest.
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


def countermovement_guess(model: Model, nodes: int, horizon: float = 1.0,
                          profile=None) -> np.ndarray:
    """z = [nodal values (muscle after muscle, Eq. 24) of the countermovement excitation
    profile on [0, horizon], horizon]: the stage-1 guess."""
    prof = countermovement_profile(model) if profile is None else profile
    A = np.array([prof(t) for t in np.linspace(0.0, horizon, nodes)]).T
    return np.concatenate([A.ravel(), [horizon]])


def liftoff_guess(model: Model, profile, *, nodes: int = 21, dt: float = 5e-4,
                  t_max: float = 2.0) -> np.ndarray:
    """z0 = [nodal values, t_f] of the paper formulation from an absolute-time profile, with
    t_f at its simulated lift-off (the guess then nearly meets Eq. 35 and F_v ≥ 0)."""
    from ...errors import MusclesimError
    from ...integrate.simulate import simulate

    x0 = model.standing_state()
    traj = simulate(model, x0, profile, t_max, dt=dt)
    if "liftoff" not in traj.events:
        raise MusclesimError(f"the guess profile does not leave the ground within {t_max} s")
    t_lo = traj.events["liftoff"]
    tau = np.linspace(0.0, 1.0, nodes)
    U = np.array([profile(tj * t_lo) for tj in tau])  # (nodes, nu)
    return np.concatenate([U.T.ravel(), [t_lo]])
