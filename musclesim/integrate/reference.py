"""A fine reference integration: scipy's Radau IIA (order 5, adaptive) with the exact Jacobian.

Used to measure the accuracy of the fixed-step schemes (``benchmarks/run.py``,
``tests/test_fastsim.py``): ẋ = f(x, u(t)) and ∂f/∂x both come from the model's casadi twin,
the tolerance is relative ``rtol`` with absolute floors scaled per state (rad, rad/s, activation,
and ``rtol``·F0 for the tendon forces), and the integration restarts at the excitation's
``breakpoints`` (kinks of the control) so that the adaptive steps never straddle one. Lift-off
(F_v = 0 falling, Eq. 35) is a terminal event located by Radau's dense output.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence

import numpy as np

from ..trajectory import Trajectory


def exact_rhs(model, excitation: Callable[[float], np.ndarray]):
    """(f(t, x), ∂f/∂x(t, x), per-state magnitude) of the exact model (its casadi twin) under
    ``excitation``: what every Radau check here integrates. The magnitudes are 1 (rad, rad/s,
    activation) and F0 for the tendon forces (absolute tolerances are rtol times them)."""
    import casadi as ca

    S = model.symbolic
    xs, us = ca.SX.sym("x", model.nx), ca.SX.sym("u", model.nu)
    jac_fn = ca.Function("rhs_jac", [xs, us], [ca.jacobian(S.rhs(xs, us), xs)])
    rhs = S.rhs

    def f(t: float, x: np.ndarray) -> np.ndarray:
        return np.asarray(rhs(x, excitation(t))).ravel()

    def jac(t: float, x: np.ndarray) -> np.ndarray:
        return np.asarray(jac_fn(x, excitation(t)))

    scale = np.ones(model.nx)
    scale[model.slices["tendon_force"]] = model.muscles.F0
    return f, jac, scale


def radau_reference(model, x0: np.ndarray, excitation: Callable[[float], np.ndarray],
                    t_final: float, *, t_eval: np.ndarray | None = None, rtol: float = 1e-9,
                    breakpoints: Sequence[float] = (),
                    stop_at_liftoff: bool = True) -> Trajectory:
    """Integrate from x0 over [0, t_final] with Radau at ``rtol``; states at ``t_eval``.

    Returns a Trajectory at the requested times that lie before lift-off (plus the lift-off
    point itself, event ``"liftoff"``, when ``stop_at_liftoff`` and it happens); ``extra``
    holds ``nfev`` and ``njev`` (one-element arrays).
    """
    from scipy.integrate import solve_ivp

    f, jac, scale = exact_rhs(model, excitation)
    grf = model.symbolic.grf

    def liftoff(t: float, x: np.ndarray) -> float:
        return float(grf(x)[1])

    liftoff.terminal = True  # type: ignore[attr-defined]
    liftoff.direction = -1  # type: ignore[attr-defined]
    atol = rtol * scale
    t_eval = np.linspace(0.0, t_final, 2) if t_eval is None else np.asarray(t_eval, float)
    edges = np.unique(np.r_[0.0, [b for b in breakpoints if 0.0 < b < t_final], t_final])
    ts, xs_out, events = [], [], {}
    x = np.asarray(x0, float)
    nfev = njev = 0
    for a, b in zip(edges[:-1], edges[1:], strict=True):
        inside = t_eval[(t_eval >= a) & ((t_eval < b) | ((b == t_final) & (t_eval <= b)))]
        sol = solve_ivp(f, (a, b), x, method="Radau", jac=jac, rtol=rtol, atol=atol,
                        dense_output=True, events=liftoff if stop_at_liftoff else None)
        if not sol.success:
            raise RuntimeError(f"Radau reference failed on [{a}, {b}]: {sol.message}")
        nfev, njev = nfev + sol.nfev, njev + sol.njev
        end = sol.t[-1]
        keep = inside[inside <= end]
        if keep.size:
            ts.append(keep)
            xs_out.append(sol.sol(keep).T)
        if stop_at_liftoff and sol.status == 1:
            t_lo = float(sol.t_events[0][0])
            events["liftoff"] = t_lo
            ts.append(np.array([t_lo]))
            xs_out.append(sol.y_events[0][:1])
            break
        x = sol.y[:, -1]
    t = np.concatenate(ts)
    X = np.vstack(xs_out)
    U = np.array([np.asarray(excitation(tk), float).reshape(model.nu) for tk in t])
    return Trajectory(t, X, U, model.state_names, model.control_names,
                      extra={"nfev": np.array([nfev]), "njev": np.array([njev])}, events=events)


def integrate_intervals(f: Callable, jac: Callable, t_nodes: np.ndarray, x_nodes: np.ndarray,
                        *, rtol: float, atol: np.ndarray | float, samples: int
                        ) -> tuple[np.ndarray, list[np.ndarray], list[np.ndarray]]:
    """Integrate ẋ = f(t, x) (Jacobian ``jac(t, x)``) with Radau from each node's state
    ``x_nodes[k]`` at ``t_nodes[k]`` to the next node's time. Returns the end states
    (intervals, nx), and per interval ``samples`` times from its start and the states there
    (dense output). Raises RuntimeError naming the interval where Radau fails."""
    from scipy.integrate import solve_ivp

    ends, ts, xs_out = [], [], []
    for k in range(t_nodes.size - 1):
        a, b = t_nodes[k], t_nodes[k + 1]
        sol = solve_ivp(f, (a, b), x_nodes[k], method="Radau", jac=jac, rtol=rtol, atol=atol,
                        dense_output=True)
        if not sol.success:
            raise RuntimeError(f"interval {k} [{a:.4f}, {b:.4f}] s: Radau failed: {sol.message}")
        ends.append(sol.y[:, -1])
        tk = np.linspace(a, b, samples + 1)[:-1]
        ts.append(tk)
        xs_out.append(sol.sol(tk).T)
    return np.array(ends), ts, xs_out


def interval_defects(model, t_nodes: np.ndarray, x_nodes: np.ndarray,
                     controls: Callable[[np.ndarray], np.ndarray], *, rtol: float = 1e-8,
                     samples: int = 4) -> dict:
    """Verify a motion node by node with the *exact* model (no smoothing): from each node's
    state, integrate ẋ = f(x, u(t)) with Radau (``rtol``, the exact Jacobian) under the
    motion's controls to the next node, and compare with the next node's state.

    A whole-motion re-simulation of an open-loop-unstable motion (balancing on the toe hinge)
    falls over whatever the accuracy of the solution; the defect over one interval is what the
    transcription's accuracy and the smoothing of the model decide. Returns the largest defect
    per state group (rad, rad/s, activation, N — the tendon forces also in units of F0) and
    ``defects`` (intervals, nx): end of the re-simulation minus the next node; the
    COM-height defect (m), where the worst ones are, and ``trajectory``: the piecewise
    re-simulation (``samples`` points per interval, each interval's start included), on which
    a trajectory audit sees the exact model between the nodes.
    """
    S = model.symbolic
    f, jac, scale = exact_rhs(model, lambda t: controls(np.array([t]))[0])
    t_nodes = np.asarray(t_nodes, float)
    x_nodes = np.asarray(x_nodes, float)
    ends, ts, xs_out = integrate_intervals(f, jac, t_nodes, x_nodes, rtol=rtol,
                                           atol=rtol * scale, samples=samples)
    D = ends - x_nodes[1:]
    out: dict = {"intervals": int(D.shape[0]), "rtol": rtol, "defects": D}
    names = model.state_names
    for group, sl in model.slices.items():
        block = np.abs(D[:, sl])
        k, i = np.unravel_index(int(np.argmax(block)), block.shape)
        out[f"max_{group}"] = float(block[k, i])
        out[f"worst_{group}"] = {"state": names[sl][i], "interval": int(k),
                                 "t": float(t_nodes[k])}
    out["max_tendon_force_F0"] = float(np.max(np.abs(D[:, model.slices["tendon_force"]])
                                              / model.muscles.F0))
    com = np.array([np.asarray(S.com(x)[0]).ravel()[1] for x in ends])
    com_n = np.array([np.asarray(S.com(x)[0]).ravel()[1] for x in x_nodes[1:]])
    dcom = np.abs(com - com_n)
    out["max_com_height_m"] = float(dcom.max())
    out["worst_com_height"] = {"interval": int(np.argmax(dcom)),
                               "t": float(t_nodes[int(np.argmax(dcom))])}
    t = np.concatenate([*ts, t_nodes[-1:]])
    X = np.vstack([*xs_out, ends[-1:]])
    U = controls(t)
    out["trajectory"] = Trajectory(t, X, U, model.state_names, model.control_names)
    return out


def verify_collocation(model, solution) -> dict:
    """:func:`interval_defects` of a collocation solution (:mod:`musclesim.ocp.collocation`) on
    its own mesh: the exact model integrated by Radau from every mesh node to the next under
    the solution's controls; ``{"error": ...}`` when an interval cannot be integrated."""
    N = int(solution.info["intervals"])
    t_mesh = np.linspace(0.0, float(solution.tf), N + 1)
    traj = solution.trajectory
    idx = [int(np.argmin(np.abs(traj.t - tk))) for tk in t_mesh]
    try:
        return interval_defects(model, t_mesh, traj.x[idx], solution.controls)
    except RuntimeError as exc:
        return {"error": str(exc)}
