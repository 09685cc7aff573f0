"""EventTime (t_f = first zero of a signal) against a closed form: a push-off on a massless leg.

A point mass m sits on a massless leg that pushes with u F_max (u_min <= u <= 1) while the leg
is shorter than L; the state is (y, ydot), y(0) = y0 < L, ydot(0) = 0, and in contact
ydd = u F_max / m - g. The event is the leg reaching full length, signal L - y ("falling"), and
the apex J = y + ydot^2 / (2 g) at the event is maximised. By the work-energy theorem
m g J = m g y0 + F_max * int u dy. With u_min F_max / m > g the mass never moves down, dy >= 0,
and the optimum is u = 1 before the event: the take-off speed follows from
v^2 = 2 a (L - y0) with a = F_max / m - g, so J* = L + v^2 / (2 g), at t* = sqrt(2 (L - y0) / a).
(With u_min = 0 this is *not* the optimum: letting the mass drop first lengthens the push, a
countermovement, and SLSQP finds such points; hence the lower bound U_MIN = 0.5, with which
every admissible control also reaches the event inside the horizon.)

Why the tolerances are tight: with u constant the acceleration is constant, y is quadratic in t
and RK4 integrates it exactly (to rounding). The only approximation is the linear interpolation
of the crossing inside its step. When t* falls on a grid point (horizon = t* N / K) it is exact
too, so J and t_e match to ~1e-9 (rounding and SLSQP's stopping at the bound). On a generic
grid, y lies below its chord by at most a h^2 / 8, which gives the bound
0 <= J* - J_e <= a^2 h^2 / (8 g) (the interpolated ydot is exact at the interpolated time).
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from musclesim.errors import MusclesimError
from musclesim.ocp import (
    Adjoint,
    CentralDifferences,
    EventTime,
    ForwardDifferences,
    ParameterOptimization,
    Problem,
    evaluate_gradient,
    solve,
)

M, F_MAX, G, L, Y0 = 2.0, 60.0, 9.81, 1.0, 0.6
ACC = F_MAX / M - G
T_STAR = math.sqrt(2.0 * (L - Y0) / ACC)
J_STAR = L + 2.0 * ACC * (L - Y0) / (2.0 * G)
N_STEPS, K_EVENT = 60, 24
HORIZON_ALIGNED = T_STAR * N_STEPS / K_EVENT  # t* on grid point 24 of 60
NODES = 5
U_MIN = 0.5  # U_MIN * F_MAX / M > G: no countermovement (module docstring)


def _vec(backend: str, *items):
    if backend == "casadi":
        import casadi as ca

        return ca.vertcat(*items)
    return np.array(items, dtype=float)


def push_off(backend: str = "casadi", horizon: float = HORIZON_ALIGNED, *,
             direction: str = "falling", horizon_bounds: tuple[float, float] | None = None,
             **extra) -> Problem:
    """The push-off problem; ``extra`` adds or overrides Problem fields."""
    sign = 1.0 if direction == "falling" else -1.0
    fields = dict(
        dynamics=lambda t, x, u: _vec(backend, x[1], u[0] * F_MAX / M - G),
        x0=[Y0, 0.0], state_names=["y", "ydot"], control_names=["u"],
        final_time=EventTime(lambda t, x, u, xdot: sign * (L - x[0]), direction=direction,
                             horizon=horizon, horizon_bounds=horizon_bounds,
                             name="full_extension"),
        terminal_cost=lambda tf, xf: -(xf[0] + xf[1] ** 2 / (2.0 * G)),  # maximise the apex
        control_bounds={"u": (U_MIN, 1.0)}, backend=backend, name="push_off",
    )
    fields.update(extra)
    return Problem(**fields)


def method(**kw) -> ParameterOptimization:
    base = dict(nodes=NODES, steps=N_STEPS, scheme="rk4", verbose=False, max_iter=100)
    base.update(kw)
    return ParameterOptimization(**base)


def before_event_nodes(horizon: float) -> np.ndarray:
    """Nodes whose hat functions reach into [0, t*) (the others cannot affect J)."""
    tau = np.linspace(0.0, 1.0, NODES) * horizon
    prev = np.concatenate([[0.0], tau[:-1]])
    return np.flatnonzero(prev < T_STAR)


# ------------------------------------------------------------------------------------- API
ENGINE_GRADIENTS = [
    ("loop", Adjoint()), ("loop", ForwardDifferences()), ("loop", CentralDifferences()),
    ("compiled", Adjoint()), ("compiled", ForwardDifferences()),
    ("compiled", ForwardDifferences(lanes=8)), ("compiled", ForwardDifferences(lanes=4)),
]


@pytest.mark.parametrize("engine,gradient", ENGINE_GRADIENTS,
                         ids=[f"{e}-{g.name}{getattr(g, 'lanes', None) or ''}"
                              for e, g in ENGINE_GRADIENTS])
def test_push_off_optimum_every_engine(engine, gradient):
    """The closed form (u = 1, J*, t*) on every engine x gradient of the step map (casadi
    backend), the horizon free so that the final-time column of the control map is exercised."""
    if engine == "compiled":
        pytest.importorskip("musclesim.native.compiled")
        from musclesim.native.compiled import compilation_enabled

        if not compilation_enabled():
            pytest.skip("no C compiler / MUSCLESIM_COMPILE=0")
    prob = push_off("casadi", HORIZON_ALIGNED, horizon_bounds=(0.9 * HORIZON_ALIGNED,
                                                                1.1 * HORIZON_ALIGNED))
    z0 = np.append(np.full(NODES, 0.6), HORIZON_ALIGNED)
    sol = solve(prob, method(gradient=gradient, engine=engine), z0=z0)
    assert sol.success, sol.message
    assert -sol.J == pytest.approx(J_STAR, abs=2e-6)
    np.testing.assert_allclose(sol.z[before_event_nodes(sol.z[-1])], 1.0, atol=1e-6)
    # the gradient at a common interior point agrees with central differences on numpy
    z = np.append(np.linspace(0.6, 0.9, NODES), HORIZON_ALIGNED)
    got = evaluate_gradient(prob, method(gradient=gradient, engine=engine), z)
    ref = evaluate_gradient(push_off("numpy", HORIZON_ALIGNED, horizon_bounds=(
        0.9 * HORIZON_ALIGNED, 1.1 * HORIZON_ALIGNED)), method(gradient="central"), z)
    assert got["J"] == pytest.approx(ref["J"], rel=1e-12)
    tol = 1e-9 if isinstance(gradient, Adjoint) else 1e-5
    np.testing.assert_allclose(got["dJ"], ref["dJ"], rtol=tol, atol=tol)


def test_event_time_validation():
    with pytest.raises(MusclesimError, match="direction"):
        EventTime(lambda t, x, u, xd: x[0], direction="down", horizon=1.0)
    with pytest.raises(MusclesimError, match="horizon"):
        EventTime(lambda t, x, u, xd: x[0], horizon=0.0)
    with pytest.raises(MusclesimError, match="lower <= horizon <= upper"):
        EventTime(lambda t, x, u, xd: x[0], horizon=1.0, horizon_bounds=(1.5, 2.0))
    with pytest.raises(MusclesimError, match="horizon_bounds"):
        EventTime(lambda t, x, u, xd: x[0], horizon=1.0, horizon_bounds=3.0)
    assert EventTime(lambda t, x, u, xd: x[0], horizon=1.0, horizon_bounds=(0.5, 2)).free_horizon
    with pytest.raises(MusclesimError, match="callable"):
        EventTime(1.0, horizon=1.0)
    p = push_off("numpy")
    assert p.event is not None and not p.free_final_time
    with pytest.raises(MusclesimError, match="integral"):
        solve(p, method(path_constraints="nodes"))


# ----------------------------------------------------------------------- closed-form optimum
@pytest.mark.parametrize("backend,gradient", [("casadi", "exact"), ("numpy", "forward"),
                                              ("casadi", "central")])
def test_push_off_optimum(backend, gradient):
    sol = solve(push_off(backend), method(gradient=gradient), z0=np.full(NODES, 0.6))
    assert sol.success, sol.message
    # u = 1 wherever it can matter (nodes after the event have zero gradient and stay put)
    active = before_event_nodes(HORIZON_ALIGNED)
    np.testing.assert_allclose(sol.z[active], 1.0, atol=1e-8)
    # RK4 exact for constant acceleration and t* on a grid point: J and t_e to rounding level
    assert abs(-sol.J - J_STAR) < 1e-9 * J_STAR
    assert abs(sol.info["event_time"] - T_STAR) < 1e-9
    assert sol.info["horizon"] == pytest.approx(HORIZON_ALIGNED)  # the grid spans T
    assert sol.tf == sol.info["event_time"]  # the final time is the event


@pytest.mark.parametrize("backend,gradient", [("casadi", "exact"), ("numpy", "central")])
def test_push_off_optimum_free_horizon(backend, gradient):
    """T free in [0.4, 0.6]: same optimum; J_e stays within the interpolation bound of the
    step h = T / N the optimiser ends with (and never above J*)."""
    p = push_off(backend, 0.5, horizon_bounds=(0.4, 0.6))
    sol = solve(p, method(gradient=gradient), z0=np.append(np.full(NODES, 0.6), 0.5))
    assert sol.success, sol.message
    T = sol.z[-1]
    assert sol.info["horizon"] == T and 0.4 <= T <= 0.6
    np.testing.assert_allclose(sol.z[before_event_nodes(T)], 1.0, atol=1e-8)
    h = T / N_STEPS
    err = J_STAR - (-sol.J)
    assert -1e-12 <= err <= ACC ** 2 * h ** 2 / (8.0 * G) + 1e-12
    assert abs(sol.info["event_time"] - T_STAR) < 2e-3  # |t_lin - t*| <= a h^2 / (8 v)


@pytest.mark.parametrize("backend", ["casadi", "numpy"])
def test_event_reads_are_chord_interpolations(backend):
    """Generic grid (t* inside a step). Rows are read at the event as chords of their grid
    values with the signal's fraction s. With u = 1, y = y0 + a t^2 / 2 and the apex
    J(t) = y + ydot^2 / (2g) = y0 + (a / 2)(1 + a / g) t^2 are both quadratic in t, and a
    chord of t^2 at s is t_lin^2 + s (1 - s) h^2: where the chord of y reaches L, the chord of
    J equals J* exactly, while the interpolated time t_lin = t_{k-1} + s h lies below t* by
    t* - t_lin ~ a s (1 - s) h^2 / (2 v) (y is convex: its chord reaches L early)."""
    horizon, steps = 0.5, 44
    h = horizon / steps
    frac = T_STAR / h - math.floor(T_STAR / h)
    assert 0.2 < frac < 0.8  # really inside a step
    m = method(steps=steps, gradient="central")
    r = evaluate_gradient(push_off(backend, horizon), m, np.ones(NODES))
    assert -r["J"] == pytest.approx(J_STAR, abs=1e-12)
    sol = solve(push_off(backend, horizon), method(steps=steps, max_iter=1), z0=np.ones(NODES))
    v = ACC * T_STAR
    lag = T_STAR - sol.info["event_time"]
    expected = ACC * frac * (1 - frac) * h ** 2 / (2 * v)
    assert lag == pytest.approx(expected, rel=0.05)  # visible, and of the predicted size


def test_rising_direction_same_event():
    zs = np.full(NODES, 0.8)
    a = evaluate_gradient(push_off("numpy"), method(gradient="central"), zs)
    b = evaluate_gradient(push_off("numpy", direction="rising"), method(gradient="central"), zs)
    assert a["J"] == pytest.approx(b["J"], rel=1e-14)
    np.testing.assert_allclose(a["dJ"], b["dJ"], rtol=1e-9, atol=1e-12)


# ----------------------------------------------------------------------------- gradients
def rich(backend: str, free_horizon: bool = False) -> Problem:
    """The push-off with every term that passes through the crossing: t_e in the terminal cost,
    a running cost, a terminal inequality, and state and control path integrals (Eqs. 12-15)
    that are active before the event; optionally with the horizon T as the last parameter."""
    bounds = (0.4, 0.6) if free_horizon else None
    return push_off(
        backend, 0.5, horizon_bounds=bounds,
        terminal_cost=lambda tf, xf: -(xf[0] + xf[1] ** 2 / (2.0 * G)) + 0.3 * tf,
        running_cost=lambda t, x, u: 0.5 * u[0] ** 2 + 0.1 * x[1] * t,
        terminal_inequality=lambda tf, xf: _vec(backend, xf[1] - 3.0, tf - 0.4),
        path_state_inequality=lambda t, x: _vec(backend, 0.7 - x[0]),
        path_control_inequality=lambda t, x, u: _vec(backend, u[0] - 0.9),
    )


@pytest.mark.parametrize("free_horizon", [False, True])
def test_exact_gradient_equals_central_differences(free_horizon):
    rng = np.random.default_rng(20261216)
    p_cas, p_np = rich("casadi", free_horizon), rich("numpy", free_horizon)
    m_steps = dict(steps=40)
    for _ in range(3):
        z = rng.uniform(0.6, 1.0, NODES)
        z[0] = 0.95  # the control path integral (u <= 0.9) is active near t = 0
        if free_horizon:
            z = np.append(z, rng.uniform(0.45, 0.55))
        ex = evaluate_gradient(p_cas, method(gradient="exact", **m_steps), z)
        cd = evaluate_gradient(p_cas, method(gradient="central", **m_steps), z)
        cn = evaluate_gradient(p_np, method(gradient="central", **m_steps), z)
        assert ex["ok"] and cd["ok"] and cn["ok"]
        # same map on both backends
        assert ex["J"] == pytest.approx(cn["J"], rel=1e-12)
        np.testing.assert_allclose(ex["c"], cn["c"], rtol=1e-10, atol=1e-14)
        assert np.all(ex["c"][2:] + 1e-6 > 1e-6)  # the path integrals are really active
        for fd in (cd, cn):
            scale = max(1.0, np.max(np.abs(ex["dJ"])))
            np.testing.assert_allclose(fd["dJ"], ex["dJ"], rtol=1e-6, atol=1e-6 * scale)
            for i in range(ex["dc"].shape[0]):
                row_scale = max(1e-3, np.max(np.abs(ex["dc"][i])))
                np.testing.assert_allclose(fd["dc"][i], ex["dc"][i], rtol=1e-6,
                                           atol=1e-6 * row_scale)


# ----------------------------------------------------------------------------- rejection
@pytest.mark.parametrize("backend", ["casadi", "numpy"])
def test_no_event_is_rejected(backend):
    z_weak = np.full(NODES, 0.3)  # 0.3 F_max / m < g: the mass sinks, the leg never extends
    weak = push_off(backend, control_bounds={"u": (0.0, 1.0)})
    r = evaluate_gradient(weak, method(gradient="central"), z_weak)
    assert not r["ok"]
    sol = solve(weak, method(gradient="central"), z0=z_weak)
    assert not sol.success
    assert "no falling zero crossing" in sol.message and "full_extension" in sol.message


def test_trial_point_without_event_gets_the_penalty():
    """The safeguard wrapper reports a no-event trial point as far worse than the iterate."""
    from musclesim.ocp.evaluation import Evaluator
    from musclesim.ocp.gradients import BatchRunner
    from musclesim.ocp.nlp import PENALTY, Progress, ScaledFunctions
    from musclesim.ocp.transcription import transcribe

    m = method(gradient="exact", scaling=False)
    _t = transcribe(push_off("casadi", control_bounds={"u": (0.0, 1.0)}), m)
    tr, sh = _t.layout, _t.shooting
    ev = Evaluator(tr, sh, BatchRunner(sh), np.ones(tr.nz))
    good, weak = np.full(NODES, 0.9), np.full(NODES, 0.3)
    prog = Progress(tr, ev, None, 0.0, None, good)
    fns = ScaledFunctions(tr, ev, 1.0, np.ones(tr.nc), prog)
    assert fns.J(weak) == pytest.approx(ev.point(good).J + PENALTY)
    assert fns.J(good) == pytest.approx(ev.point(good).J)


# -------------------------------------------------------------- integrals stop at the event
@pytest.mark.parametrize("backend", ["casadi", "numpy"])
def test_path_integral_and_running_cost_stop_at_event(backend):
    """S = y - (L + 0.05) <= 0 holds up to the event and is violated after it; its integral
    (Eq. 13) must be exactly zero at the event, while the same integral over the whole
    horizon is not. A running cost L = 1 integrates to the event time."""
    z = np.ones(NODES)
    path = lambda t, x: _vec(backend, x[0] - (L + 0.05))  # noqa: E731
    one = lambda t, x, u: 1.0 + 0.0 * x[0]  # noqa: E731
    m = method(gradient="central")
    r = evaluate_gradient(push_off(backend, path_state_inequality=path), m, z)
    assert r["ok"]
    eps = m.path_epsilon
    assert r["c"][0] == -eps  # integral exactly 0 (no violated grid step before the event)
    # the same problem integrated over the whole horizon (fixed t_f = T) violates it
    fixed = push_off(backend, path_state_inequality=path, final_time=HORIZON_ALIGNED)
    rf = evaluate_gradient(fixed, m, z)
    assert rf["c"][0] + eps > 1e-3
    # running cost 1: J gains exactly the event time; the event itself is unchanged
    base = evaluate_gradient(push_off(backend), m, z)
    rc = evaluate_gradient(push_off(backend, running_cost=one), m, z)
    assert rc["J"] - base["J"] == pytest.approx(T_STAR, abs=1e-9)


@pytest.mark.parametrize("horizon_bounds", [None, (0.4, 0.6)])
def test_switching_controls_through_the_event(horizon_bounds):
    """Bang-bang (u = 1, then U_MIN after one switching time before the event): the exact
    gradient (casadi) equals central differences on the numpy backend."""
    z = np.array([0.25]) if horizon_bounds is None else np.array([0.25, 0.5])
    kw = dict(parameterization="switching", switches=1, steps=30)
    ex = evaluate_gradient(push_off("casadi", 0.5, horizon_bounds=horizon_bounds),
                           method(gradient="exact", **kw), z)
    cd = evaluate_gradient(push_off("numpy", 0.5, horizon_bounds=horizon_bounds),
                           method(gradient="central", **kw), z)
    assert ex["ok"] and cd["ok"]
    assert ex["J"] == pytest.approx(cd["J"], rel=1e-12)
    assert -ex["J"] < J_STAR  # the weaker push after the switch costs height
    np.testing.assert_allclose(cd["dJ"], ex["dJ"], rtol=1e-6)
