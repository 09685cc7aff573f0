"""Oracle tests of musclesim.goals: hand-computed metabolic rates from the published constants,
the force-rate goal against Model.rhs, fibre power along a simulated motion, numpy = casadi,
smoothed -> exact, casadi gradients against finite differences, and bad input."""

from __future__ import annotations

import casadi as ca
import numpy as np
import pytest
from scipy.integrate import solve_ivp

import musclesim as ms
from musclesim import goals
from musclesim.errors import ModelFileError, MusclesimError
from musclesim.model import curves
from musclesim.model.backend import smooth_casadi
from musclesim.model.musculotendon import fibre_state, isometric_tendon_force
from musclesim.ocp.problem import Problem

# --- the published constants, written out here by hand ---------------------------------------
SIGMA, RHO = 0.25e6, 1059.7  # Pa, kg/m^3 (Umberger et al. 2003)
S_AEROBIC = 1.5


@pytest.fixture(scope="module")
def model() -> ms.Model:
    return ms.load_model()


@pytest.fixture(scope="module")
def sym(model):
    """The casadi twin, built once (goals on casadi read its path(q))."""
    return model.symbolic


def _hand_mass(model):
    p = model.muscles
    return p.F0 / SIGMA * RHO * p.lM0


def _isometric_state(model, a: float, factor: float = 1.0) -> np.ndarray:
    """Standing posture, q_dot = 0, activation a, tendon force ``factor`` x the isometric
    equilibrium force at a (factor 1: v_CE = 0)."""
    x0 = model.standing_state()
    s = model.unpack(x0)
    act = np.full(model.n_muscles, a)
    F = factor * isometric_tendon_force(model.musculotendon_lengths(s.q), act, model.muscles)
    return model.pack(s.q, np.zeros(model.nq), act, F)


def _generic_state(model, rng) -> tuple[np.ndarray, np.ndarray]:
    """A state away from every kink: moving joints, tendon forces 0.7-1.1 x isometric."""
    x0 = model.standing_state()
    s = model.unpack(x0)
    q = s.q + rng.uniform(-0.05, 0.05, model.nq)
    qd = rng.uniform(-0.5, 0.5, model.nq)
    a = rng.uniform(0.2, 0.8, model.n_muscles)
    F = rng.uniform(0.7, 1.1, model.n_muscles) * isometric_tendon_force(
        model.musculotendon_lengths(q), a, model.muscles)
    u = a + rng.choice([-1.0, 1.0], model.n_muscles) * rng.uniform(0.05, 0.15, model.n_muscles)
    return model.pack(q, qd, a, F), u


def _compiled(model, goal, *, with_t: bool = False):
    """casadi Function (t, x, u) -> goal's running cost (its own namespace)."""
    t, x, u = ca.SX.sym("t"), ca.SX.sym("x", model.nx), ca.SX.sym("u", model.nu)
    e = goals.running_cost(goal)(t, x, u)
    return ca.Function("L", [t, x, u], [e, ca.gradient(e, ca.vertcat(t, x, u))])


# --- the fibre-type table ---------------------------------------------------------------------
def test_shipped_fibre_types_cover_every_muscle(model):
    E = goals.MetabolicEnergy(model)
    assert E.fast_twitch.shape == (model.n_muscles,)
    assert np.all((E.fast_twitch >= 0) & (E.fast_twitch <= 1))
    assert all(len(s) > 20 for s in E.fibre_type_sources)
    # soleus is the slow muscle, rectus femoris the fast one
    names = list(model.muscle_names)
    assert names[int(np.argmin(E.fast_twitch))] == "SOL"
    assert names[int(np.argmax(E.fast_twitch))] == "RF"


# --- (i) Umberger et al. (2003) by hand --------------------------------------------------------
@pytest.mark.parametrize("u_level", [0.6, 0.2])
def test_isometric_rate_is_activation_maintenance_heat(model, u_level):
    """v_CE = 0: the rate is the activation + maintenance heat of the formula, computed here
    from the published constants; no shortening heat, no work."""
    a = 0.4
    x = _isometric_state(model, a)
    u = np.full(model.nu, u_level)
    E = goals.MetabolicEnergy(model)
    parts = E.parts(0.0, x, u)
    f = E.fast_twitch
    A = u_level if u_level > a else 0.5 * (u_level + a)
    l_norm = model.fibre_lengths(x)
    assert np.any(l_norm > 1.0) and np.any(l_norm < 1.0)  # both branches of the formula
    f_l = curves.active_force_length(l_norm)
    length_factor = np.where(l_norm > 1.0, 0.4 + 0.6 * f_l, 1.0)
    hand = model.legs * _hand_mass(model) * S_AEROBIC * (128.0 * f + 25.0) * A ** 0.6 \
        * length_factor
    np.testing.assert_allclose(parts["activation_maintenance"], hand, rtol=1e-12)
    assert np.max(np.abs(parts["shortening"])) < 1e-6  # W
    assert np.max(np.abs(parts["work"])) < 1e-6
    np.testing.assert_allclose(E.rate(0.0, x, u), hand.sum(), rtol=1e-12)


@pytest.mark.parametrize("factor", [0.25, 0.8, 1.2])
def test_shortening_lengthening_heat_and_work_by_hand(model, factor):
    """Tendon force below (0.25, 0.8) or above (1.2) isometric at q_dot = 0: the fibre shortens
    or lengthens at the speed the Hill model needs (f_V = F_CE / (a f_L F0), inverted here with
    the curves); shortening heat (with the slow-twitch cap at vmax/2.5), lengthening heat and
    the work rate -F_CE v_CE equal the hand values."""
    a = 0.5
    x = _isometric_state(model, a, factor)
    u = np.full(model.nu, a)  # A = a
    p = model.muscles
    s = model.unpack(x)
    _, _, cos_a, l_norm = fibre_state(s.F, model.musculotendon_lengths(s.q), p)
    f_l, f_pe = curves.active_force_length(l_norm), curves.passive_force_length(l_norm)
    f_v = (s.F / (p.F0 * cos_a) - f_pe) / (a * f_l)
    assert np.all((f_v > 0.05) & (f_v < 1.7))  # inside the force-velocity curve, no guard
    v_ce = curves.force_velocity_inverse(f_v) * p.vmax * p.lM0  # m/s, lengthening positive
    v = v_ce / p.lM0  # lM0/s (Umberger's normalisation)
    vmax_ft, vmax_st = p.vmax, p.vmax / 2.5
    f = goals.MetabolicEnergy(model).fast_twitch
    if factor < 1:
        assert np.all(v < 0)
        heat = S_AEROBIC * a ** 2 * ((1 - f) * 100.0 / vmax_st * np.minimum(-v, vmax_st)
                                     + f * 153.0 / vmax_ft * (-v))
        if factor == 0.25:
            assert np.any(-v > vmax_st)  # the slow-twitch cap is exercised
    else:
        assert np.all(v > 0)
        heat = S_AEROBIC * a * 4.0 * 100.0 / vmax_st * v
    heat = heat * np.where(l_norm > 1.0, f_l, 1.0)
    hand_sl = model.legs * _hand_mass(model) * heat
    F_ce = a * f_l * f_v * p.F0
    hand_w = model.legs * (-F_ce * v_ce)
    parts = goals.MetabolicEnergy(model).parts(0.0, x, u)
    np.testing.assert_allclose(parts["shortening"], hand_sl, rtol=1e-10)
    np.testing.assert_allclose(parts["work"], hand_w, rtol=1e-9,
                               atol=1e-12 * np.abs(hand_w).max())
    # the fibre velocity of the goals is the Hill model's
    fk = goals.fibre_kinematics(s.F, model.musculotendon_lengths(s.q), np.zeros(p.n), s.a, p)
    np.testing.assert_allclose(fk.v_M, v_ce, rtol=1e-9, atol=1e-14)


def test_work_rate_is_fibre_power_along_a_simulated_motion(model, sym):
    """Simulate 30 ms from standing with constant excitations; at t0 the work part equals
    -F_CE v_CE with v_CE the central difference of the fibre length l_M = l~ lM0 along the
    trajectory, and F_CE = F_T / cos(alpha) - F0 f_PE."""
    x0 = model.standing_state()
    u = np.full(model.nu, 0.6)
    t0, h = 0.03, 4e-6
    sol = solve_ivp(lambda t, x: sym.rhs_numpy(t, x, u), (0.0, t0 + 2 * h), x0,
                    method="DOP853", rtol=1e-12, atol=1e-9, dense_output=True)
    assert sol.success
    p = model.muscles
    lM = [model.fibre_lengths(sol.sol(t)) * p.lM0 for t in (t0 - h, t0 + h)]
    v_fd = (lM[1] - lM[0]) / (2 * h)
    x = sol.sol(t0)
    s = model.unpack(x)
    assert np.all(s.F > 0) and np.all(np.abs(v_fd) > 1e-3)  # a real motion, no slack tendon
    _, _, cos_a, l_norm = fibre_state(s.F, model.musculotendon_lengths(s.q), p)
    F_ce = s.F / cos_a - p.F0 * curves.passive_force_length(l_norm)
    work = goals.MetabolicEnergy(model).parts(t0, x, u)["work"]
    np.testing.assert_allclose(work, model.legs * (-F_ce * v_fd), rtol=1e-6)


@pytest.mark.parametrize("factor", [0.8, 1.0, 1.2])
def test_bhargava_rates_by_hand(model, factor):
    """Bhargava et al. (2004): activation and maintenance heat from the recruitment
    sin/cos of u, g(l~) through (0, .5), (.5, .5), (1, 1), (1.5, 0), (2, 0); shortening heat
    -alpha v_CE with alpha = 0.16 a f_L F0 + 0.18 F_M (shortening) or 0.157 F_M (lengthening)."""
    a, u_level = 0.5, 0.7
    x = _isometric_state(model, a, factor)
    u = np.full(model.nu, u_level)
    p = model.muscles
    s = model.unpack(x)
    _, _, cos_a, l_norm = fibre_state(s.F, model.musculotendon_lengths(s.q), p)
    f_l, f_pe = curves.active_force_length(l_norm), curves.passive_force_length(l_norm)
    f_v = (s.F / (p.F0 * cos_a) - f_pe) / (a * f_l)
    v_ce = curves.force_velocity_inverse(f_v) * p.vmax * p.lM0
    E = goals.MetabolicEnergy(model, variant="bhargava2004")
    r = 1.0 - E.fast_twitch
    m = _hand_mass(model)
    u_st, u_ft = np.sin(np.pi / 2 * u_level), 1.0 - np.cos(np.pi / 2 * u_level)
    g = np.interp(l_norm, [0.0, 0.5, 1.0, 1.5, 2.0], [0.5, 0.5, 1.0, 0.0, 0.0])
    parts = E.parts(0.0, x, u)
    L = model.legs
    np.testing.assert_allclose(parts["activation"],
                               L * m * (40.0 * r * u_st + 133.0 * (1 - r) * u_ft), rtol=1e-12)
    np.testing.assert_allclose(parts["maintenance"],
                               L * m * g * (74.0 * r * u_st + 111.0 * (1 - r) * u_ft),
                               rtol=1e-12)
    F_m = s.F / cos_a
    alpha = np.where(v_ce <= 0, 0.16 * a * f_l * p.F0 + 0.18 * F_m, 0.157 * F_m)
    np.testing.assert_allclose(parts["shortening"], L * (-alpha * v_ce), rtol=1e-9,
                               atol=1e-9 * L * np.abs(alpha).max())
    np.testing.assert_allclose(parts["work"], L * (-a * f_l * f_v * p.F0 * v_ce), rtol=1e-9,
                               atol=1e-6)


def test_minimum_heat_rate_floor(model):
    """The heat rate of a muscle does not fall below the floor (W/kg, times its mass)."""
    x, u = _isometric_state(model, 0.3), np.full(model.nu, 0.3)
    E = goals.MetabolicEnergy(model, minimum_heat_rate=50.0)
    parts = E.parts(0.0, x, u)
    heat = parts["activation_maintenance"] + parts["shortening"] + parts["heat_floor"]
    np.testing.assert_allclose(heat, np.maximum(model.legs * _hand_mass(model) * 50.0,
                                                parts["activation_maintenance"]
                                                + parts["shortening"]), rtol=1e-12)
    assert np.any(parts["heat_floor"] > 0) and np.any(parts["heat_floor"] == 0)
    assert np.all(goals.MetabolicEnergy(model).parts(0.0, x, u)["heat_floor"] == 0)


# --- (ii) force rate against Model.rhs -----------------------------------------------------
def test_force_rate_is_the_normalised_rhs_tendon_part(model):
    rng = np.random.default_rng(1)
    G = goals.ForceRate(model)
    sl = model.slices["tendon_force"]
    for _ in range(3):
        x, u = _generic_state(model, rng)
        dF = model.rhs(0.0, x, u)[sl]
        per = (dF / model.muscles.F0) ** 2
        np.testing.assert_allclose(G.parts(0.0, x, u)["total"], model.legs * per, rtol=1e-12)
        np.testing.assert_allclose(G.rate(0.0, x, u), model.legs * per.sum(), rtol=1e-12)


# --- (iii) numpy = casadi -----------------------------------------------------------------
def _tracking(model):
    """A tracking goal on a smooth made-up reference of a state, a force and a control."""
    t = np.linspace(0.0, 0.2, 9)
    vals = np.column_stack([-0.3 - 0.5 * t, 300.0 + 1e3 * t, 0.2 + t])
    w = {"q/knee": 2.0, "tendon_force/VAS": 1e-6, "excitation/SOL": 0.5}
    return goals.Tracking(model, w, vals, time=t)


@pytest.fixture(scope="module")
def every_goal(model):
    return {
        "umberger": goals.MetabolicEnergy(model),
        "bhargava": goals.MetabolicEnergy(model, variant="bhargava2004"),
        "force_rate": goals.ForceRate(model),
        "impulse": goals.ForceImpulse(model),
        "impulse_norm": goals.ForceImpulse(model, normalised=True),
        "effort_a2": goals.Effort(model),
        "effort_u3_volume": goals.Effort(model, signal="excitation", exponent=3,
                                         volume_weighted=True),
        "effort_a1.5": goals.Effort(model, exponent=1.5),
        "tracking": _tracking(model),
        "sum": 0.5 * goals.MetabolicEnergy(model) + goals.ForceRate(model),
    }


def test_numpy_and_casadi_backends_agree(model, sym, every_goal):
    rng = np.random.default_rng(2)
    states = [_generic_state(model, rng) for _ in range(4)]
    for name, g in every_goal.items():
        fn = _compiled(model, g)
        for k, (x, u) in enumerate(states):
            t = 0.013 + 0.04 * k
            ref = g.rate(t, x, u)
            val = float(fn(t, x, u)[0])
            assert val == pytest.approx(ref, rel=1e-12, abs=1e-300), name
            assert goals.running_cost(g)(t, x, u) == pytest.approx(ref, rel=1e-15), name
        # batched rows = the scalar rate
        X = np.stack([x for x, _ in states])
        U = np.stack([u for _, u in states])
        tt = 0.013 + 0.04 * np.arange(len(states))
        np.testing.assert_allclose(g.batched(tt, X, U),
                                   [g.rate(tt[k], X[k], U[k]) for k in range(len(states))],
                                   rtol=1e-13, err_msg=name)


# --- (iv) smoothed -> exact -------------------------------------------------------------------
@pytest.mark.parametrize("kind", ["umberger", "bhargava", "force_rate", "impulse"])
def test_smoothed_rate_converges_to_the_exact_rate(model, sym, kind):
    """At a state on the kinks (v_CE = 0, u = a: error ~ width) and at a generic one (error
    ~ width^2), the smoothed casadi rate approaches the exact one: >= 10x closer for a 100x
    smaller width."""
    def build(smoothing):
        if kind in ("umberger", "bhargava"):
            return goals.MetabolicEnergy(model, variant="umberger2003" if kind == "umberger"
                                         else "bhargava2004", smoothing=smoothing)
        if kind == "force_rate":
            return goals.ForceRate(model, smoothing=smoothing)
        return goals.ForceImpulse(model, smoothing=smoothing)

    exact = build(None)
    rng = np.random.default_rng(3)
    kink = (_isometric_state(model, 0.4), np.full(model.nu, 0.4))
    cases = [kink, _generic_state(model, rng)]
    fns = {f: _compiled(model, build(f)) for f in (1.0, 0.1, 0.01)}
    for x, u in cases:
        ref = exact.rate(0.0, x, u)
        err = {f: abs(float(fn(0.0, x, u)[0]) - ref) for f, fn in fns.items()}
        assert err[1.0] > 0.0
        assert err[0.1] < err[1.0] and err[0.01] < err[0.1]
        assert err[0.01] <= err[1.0] / 10.0, err
        assert err[0.01] <= 1e-3 * max(abs(ref), 1.0), err


def test_smoothed_namespace_is_the_goals_own(model, sym):
    """running_cost builds a goal with smoothing=f from smooth_casadi(f)."""
    g = goals.MetabolicEnergy(model, smoothing=0.5)
    x, u = _isometric_state(model, 0.3), np.full(model.nu, 0.3)
    direct = float(ca.Function("d", [], [g.rate(0.0, ca.DM(x), ca.DM(u), smooth_casadi(0.5))])()
                   ["o0"])
    assert float(_compiled(model, g)(0.0, x, u)[0]) == pytest.approx(direct, rel=1e-14)


# --- (v) casadi gradients against finite differences of the numpy goal ---------------------
def test_casadi_gradients_match_central_differences(model, sym, every_goal):
    rng = np.random.default_rng(4)
    x, u = _generic_state(model, rng)
    t = 0.077  # between reference knots
    z = np.concatenate([[t], x, u])
    scale = np.concatenate([[0.01], np.ones(2 * model.nq), np.ones(model.n_muscles),
                            model.muscles.F0, np.ones(model.nu)])
    nx = model.nx
    for name, g in every_goal.items():
        fn = _compiled(model, g)
        grad = np.asarray(fn(t, x, u)[1]).ravel()

        def f(zz, g=g):
            return g.rate(zz[0], zz[1:1 + nx], zz[1 + nx:])

        fd = np.empty_like(z)
        for i in range(z.size):
            h = 1e-6 * scale[i]
            e = np.zeros_like(z)
            e[i] = h
            fd[i] = (f(z + e) - f(z - e)) / (2 * h)
        np.testing.assert_allclose(grad * scale, fd * scale, rtol=2e-5,
                                   atol=1e-6 * np.max(np.abs(fd * scale)), err_msg=name)


# --- (vi) effort, impulse, tracking ---------------------------------------------------------
def test_effort_is_the_sum_of_powers(model):
    rng = np.random.default_rng(5)
    x, u = _generic_state(model, rng)
    a = model.unpack(x).a
    assert goals.Effort(model).rate(0.0, x, u) == pytest.approx(model.legs * np.sum(a ** 2),
                                                                rel=1e-14)
    e3 = goals.Effort(model, signal="excitation", exponent=3)
    assert e3.rate(0.0, x, u) == pytest.approx(model.legs * np.sum(u ** 3), rel=1e-14)
    ev = goals.Effort(model, volume_weighted=True)
    V = model.muscles.F0 / SIGMA * model.muscles.lM0
    w = model.n_muscles * V / V.sum()
    assert np.mean(ev.weights) == pytest.approx(1.0)
    assert ev.rate(0.0, x, u) == pytest.approx(model.legs * np.sum(w * a ** 2), rel=1e-14)
    half = goals.Effort(model, exponent=1.5)
    assert half.rate(0.0, x, u) == pytest.approx(model.legs * np.sum(a ** 1.5), rel=1e-14)


def test_impulse_is_the_transmitted_force(model):
    rng = np.random.default_rng(6)
    x, u = _generic_state(model, rng)
    s = model.unpack(x)
    F = s.F.copy()
    F[0] = -3.0  # an overshoot below slack transmits nothing
    x = model.pack(s.q, s.qd, s.a, F)
    Fpos = np.maximum(F, 0.0)
    assert goals.ForceImpulse(model).rate(0.0, x, u) == pytest.approx(
        model.legs * Fpos.sum(), rel=1e-14)
    assert goals.ForceImpulse(model, normalised=True).rate(0.0, x, u) == pytest.approx(
        model.legs * np.sum(Fpos / model.muscles.F0), rel=1e-14)


def test_tracking_is_zero_on_the_reference_and_the_weighted_offset_off_it(model, sym):
    t = np.linspace(0.0, 0.1, 11)
    x0, u0 = model.standing_state(), np.full(model.nu, 0.1)
    X = np.array([x0 + np.sin(10 * tk) * 0.01 for tk in t])
    U = np.array([u0 + tk for tk in t])
    traj = ms.Trajectory(t, X, U, model.state_names, model.control_names)
    weights = {"q/knee": 2.0, "tendon_force/VAS": 1e-3, "excitation/GAS": 3.0}
    g = goals.Tracking(model, weights, traj)
    tq = 0.0437
    x_ref = np.array([np.interp(tq, t, X[:, i]) for i in range(model.nx)])
    u_ref = np.array([np.interp(tq, t, U[:, i]) for i in range(model.nu)])
    assert g.rate(tq, x_ref, u_ref) == pytest.approx(0.0, abs=1e-20)
    for tk, xk, uk in zip(t, X, U, strict=True):  # on every sample
        assert g.rate(tk, xk, uk) == pytest.approx(0.0, abs=1e-20)
    dx = np.zeros(model.nx)
    dx[model.state_index("q/knee")] = 0.1
    dx[model.state_index("tendon_force/VAS")] = 5.0
    du = np.zeros(model.nu)
    du[model.control_names.index("excitation/GAS")] = -0.2
    want = 2.0 * 0.1 ** 2 + 1e-3 * 5.0 ** 2 + 3.0 * 0.2 ** 2
    assert g.rate(tq, x_ref + dx, u_ref + du) == pytest.approx(want, rel=1e-12)
    parts = g.parts(tq, x_ref + dx, u_ref + du)
    assert parts["q/knee"] == pytest.approx(0.02, rel=1e-12)
    # casadi with a symbolic time, and outside the samples (held at the end values)
    fn = _compiled(model, g)
    assert float(fn(tq, x_ref + dx, u_ref + du)[0]) == pytest.approx(want, rel=1e-12)
    assert g.rate(0.5, X[-1], U[-1]) == pytest.approx(0.0, abs=1e-20)
    assert float(fn(0.5, X[-1], U[-1])[0]) == pytest.approx(0.0, abs=1e-20)
    assert float(fn(-0.5, X[0], U[0])[0]) == pytest.approx(0.0, abs=1e-20)


# --- combinators and the Problem interface -----------------------------------------------------
def test_weighted_sum_and_problem_interface(model, sym):
    rng = np.random.default_rng(7)
    x, u = _generic_state(model, rng)
    E, R = goals.MetabolicEnergy(model), goals.ForceRate(model)
    L = 0.5 * E + R
    assert isinstance(L, goals.Sum) and len(L.terms) == 2
    want = 0.5 * E.rate(0.0, x, u) + R.rate(0.0, x, u)
    assert L.rate(0.0, x, u) == pytest.approx(want, rel=1e-14)
    assert sum(L.parts(0.0, x, u).values()) == pytest.approx(want, rel=1e-14)
    assert (2.0 * (0.5 * E)).weight == 1.0
    assert sum([E, R]).rate(0.0, x, u) == pytest.approx(E.rate(0.0, x, u) + R.rate(0.0, x, u))
    terms = goals.cost_terms(L, weight=2.0)
    assert terms["running_cost"](0.0, x, u) == pytest.approx(2 * want, rel=1e-14)
    np.testing.assert_allclose(terms["batched_running_cost"](np.zeros(1), x[None], u[None]),
                               [2 * want], rtol=1e-14)
    expr = terms["running_cost"](ca.SX.sym("t"), ca.SX.sym("x", model.nx),
                                 ca.SX.sym("u", model.nu))
    assert isinstance(expr, ca.SX) and expr.shape == (1, 1)
    prob = Problem(dynamics=model.rhs, x0=x, state_names=model.state_names,
                   control_names=model.control_names, **terms)
    assert prob.running_cost(0.0, x, u) == pytest.approx(2 * want, rel=1e-14)
    p = E.parts(0.0, x, u)
    np.testing.assert_allclose(p["total"], p["activation_maintenance"] + p["shortening"]
                               + p["heat_floor"] + p["work"], rtol=1e-13)
    assert E.rate(0.0, x, u) == pytest.approx(p["total"].sum(), rel=1e-14)


# --- bad input ---------------------------------------------------------------------------------
def test_unknown_signal_names_what_is_valid(model):
    with pytest.raises(MusclesimError, match=r"unknown signal 'q/kne'.*q/knee.*valid: "):
        goals.Tracking(model, ["q/kne"], np.zeros((2, 1)), time=[0.0, 1.0])
    with pytest.raises(MusclesimError, match="strictly increasing"):
        goals.Tracking(model, ["q/knee"], np.zeros((2, 1)), time=[1.0, 1.0])
    with pytest.raises(MusclesimError, match=r"shape \(3, 2\), expected \(3, 1\)"):
        goals.Tracking(model, ["q/knee"], np.zeros((3, 2)), time=[0.0, 1.0, 2.0])
    with pytest.raises(MusclesimError, match="weight of 'q/knee'"):
        goals.Tracking(model, {"q/knee": -1.0}, np.zeros((2, 1)), time=[0.0, 1.0])


@pytest.mark.parametrize("p", [0, -2, float("nan")])
def test_effort_exponent_must_be_positive(model, p):
    with pytest.raises(MusclesimError, match=r"exponent p must be .*> 0.*valid: p > 0"):
        goals.Effort(model, exponent=p)


def test_other_bad_arguments(model):
    with pytest.raises(MusclesimError, match=r"unknown signal 'activations'.*valid: activation"):
        goals.Effort(model, signal="activations")
    with pytest.raises(MusclesimError, match=r"unknown variant 'umberger2010'.*valid: "
                                             r"umberger2003, bhargava2004"):
        goals.MetabolicEnergy(model, variant="umberger2010")
    with pytest.raises(MusclesimError, match="smoothing must be None"):
        goals.ForceRate(model, smoothing=0.0)
    with pytest.raises(MusclesimError, match="no fast-twitch fraction for muscle 'GMAX'"):
        goals.MetabolicEnergy(model, fibre_types={m: 0.5 for m in model.muscle_names[:-1]})


def _write_table(path, rows):
    text = "name,fast_twitch_fraction,source\n" + "".join(
        f'{n},{f},"{src}"\n' for n, f, src in rows)
    path.write_text(text)
    return path


def test_fibre_table_missing_a_muscle(model, tmp_path):
    rows = [(m, 0.5, "test") for m in model.muscle_names if m != "VAS"]
    file = _write_table(tmp_path / "fibre_types.csv", rows)
    with pytest.raises(ModelFileError, match=r"no row for muscle\(s\) VAS.*valid: one row for "
                                             r"every muscle of the model: SOL, GAS") as exc:
        goals.MetabolicEnergy(model, fibre_types=file)
    assert str(file) in str(exc.value)


@pytest.mark.parametrize("bad", ["1.5", "-0.1", "45", "fast"])
def test_fibre_table_fraction_outside_0_1(model, tmp_path, bad):
    rows = [(m, bad if m == "RF" else 0.5, "test") for m in model.muscle_names]
    file = _write_table(tmp_path / "fibre_types.csv", rows)
    with pytest.raises(ModelFileError, match=r"row 7, field 'fast_twitch_fraction': fast-twitch "
                                             r"fraction '.*' of muscle 'RF' is not in \[0, 1\]"):
        goals.MetabolicEnergy(model, fibre_types=file)


def test_fibre_table_missing_file_or_column(model, tmp_path):
    with pytest.raises(ModelFileError, match="fibre-type table not found"):
        goals.load_fibre_types(tmp_path / "none.csv", model.muscle_names)
    bad = tmp_path / "cols.csv"
    bad.write_text("name,fraction,source\nSOL,0.2,x\n")
    with pytest.raises(ModelFileError, match="missing column 'fast_twitch_fraction'"):
        goals.load_fibre_types(bad, model.muscle_names)
