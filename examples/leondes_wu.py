"""The appendix benchmark of Pandy, Anderson & Hull (1992): the Leondes-Wu problem (Eqs. A-1..A-5).

    minimise J = 1/2 int_0^5 (x1^2 + x2^2) dt,  x1' = x2,  x2' = x2 - x1 + u,
    x(0) = (0.231, 1.126),  |u| <= 0.8.

Run ``python examples/leondes_wu.py`` for the convergence study (nodes 5, 11, 21, 41, 81 and
bang-bang switching times), or ``--json`` for one JSON object.
"""

from __future__ import annotations

import numpy as np

from musclesim.ocp import ParameterOptimization, Problem, solve

X0 = (0.231, 1.126)
T_FINAL = 5.0
U_MAX = 0.8


def _f(t, x, u):
    return np.array([x[1], x[1] - x[0] + u[0]])


def _F(t, X, U):
    return np.stack([X[:, 1], X[:, 1] - X[:, 0] + U[:, 0]], axis=1)


def _L(t, x, u):
    return 0.5 * (x[0] ** 2 + x[1] ** 2)


def _Lb(t, X, U):
    return 0.5 * (X[:, 0] ** 2 + X[:, 1] ** 2)


def _f_ca(t, x, u):
    import casadi as ca

    return ca.vertcat(x[1], x[1] - x[0] + u[0])


def build_problem(*, backend: str = "numpy", batched: bool = True) -> Problem:
    """The Leondes-Wu problem (Eqs. A-1 to A-4) as a :class:`musclesim.ocp.Problem`."""
    if backend == "casadi":
        return Problem(dynamics=_f_ca, x0=X0, state_names=["x1", "x2"], control_names=["u"],
                       final_time=T_FINAL, running_cost=_L, control_bounds={"u": (-U_MAX, U_MAX)},
                       backend="casadi", name="leondes-wu")
    return Problem(
        dynamics=_f, x0=X0, state_names=["x1", "x2"], control_names=["u"], final_time=T_FINAL,
        running_cost=_L, control_bounds={"u": (-U_MAX, U_MAX)},
        batched_dynamics=_F if batched else None, batched_running_cost=_Lb if batched else None,
        name="leondes-wu",
    )


def costate_switching_function(sol) -> np.ndarray:
    """Costate lambda_2 along ``sol.trajectory`` (Pontryagin's necessary conditions).

    H = (x1^2 + x2^2)/2 + lambda_1 x2 + lambda_2 (x2 - x1 + u), lambda(t_f) = 0,
    lambda_1' = -x1 + lambda_2, lambda_2' = -x2 - lambda_1 - lambda_2. H is minimised by
    u = -0.8 sign(lambda_2): an optimal bang-bang control switches where lambda_2 changes sign.
    """
    from scipy.integrate import solve_ivp

    traj = sol.trajectory
    t, keep = np.unique(traj.t, return_index=True)  # zero-length arcs repeat grid times
    x1, x2 = traj["x1"][keep], traj["x2"][keep]

    def rhs(s, lam):
        return [-np.interp(s, t, x1) + lam[1], -np.interp(s, t, x2) - lam[0] - lam[1]]

    out = solve_ivp(rhs, (t[-1], t[0]), [0.0, 0.0], t_eval=t[::-1], rtol=1e-10, atol=1e-12,
                    max_step=float(np.max(np.diff(t))))
    return np.interp(traj.t, t, out.y[1][::-1])


def study(*, nodes=(5, 11, 21, 41, 81), switches=(1, 2, 3), verbose: bool = False) -> dict:
    """Convergence study: nodal (linear) controls, then bang-bang switching times."""
    problem = build_problem()
    results: dict[str, dict] = {}
    for w in nodes:
        sol = solve(problem, ParameterOptimization(nodes=w, tol=1e-12, max_iter=500,
                                                   verbose=verbose))
        results[f"linear-{w}"] = {"J": sol.J, "iterations": sol.nit, "wall_time": sol.wall_time,
                                  "success": sol.success, "nfev": sol.nfev, "ngev": sol.ngev}
    best_switching = None
    for k in switches:
        for first in ("lower", "upper"):
            sol = solve(problem, ParameterOptimization(
                parameterization="switching", switches=k, first_level=first, steps=1000,
                tol=1e-12, verbose=verbose))
            results[f"switching-{k}-{first}"] = {
                "J": sol.J, "iterations": sol.nit, "wall_time": sol.wall_time,
                "success": sol.success, "switch_times": (sol.z * T_FINAL).tolist(),
            }
            if sol.success and (best_switching is None or sol.J < best_switching.J - 1e-9):
                best_switching = sol
    lam2 = costate_switching_function(best_switching)
    t = best_switching.trajectory.t
    ts = best_switching.z * T_FINAL
    inner = t < T_FINAL - 0.05  # lambda(t_f) = 0: ignore the sign of round-off at the very end
    sign_changes = np.unique(t[1:][inner[1:] & (np.diff(np.sign(lam2)) != 0)])
    # lowest J; among equal J (to 1e-6) the first, i.e. the fewest parameters
    ranked = [(round(r["J"], 6) if r["success"] else np.inf, i, name)
              for i, (name, r) in enumerate(results.items())]
    _, _, best_name = min(ranked)
    best = (best_name, results[best_name])
    judge(results, best_switching.J)
    return {
        "results": results,
        "best": {"parameterization": best[0], "J": best[1]["J"]},
        "true_optimum": {
            "J": best_switching.J,
            "switch_times": ts.tolist(),
            "costate_sign_changes": sign_changes.tolist(),
            "paper_J_star": 5.86,
            "paper_excess_percent": 100.0 * (5.86 - best_switching.J) / best_switching.J,
            "note": f"single switch u=-0.8 -> +0.8 at t={float(ts[0]):.4f} s",
        },
    }


def one_switch_scan(first: str, *, grid: int = 501, steps: int = 5000) -> tuple[float, float]:
    """The best one-switch bang-bang control that starts at the ``first`` level, by brute force:
    J(t_s) on ``grid`` switch times (RK4, ``steps`` steps, the switching step split exactly
    by its fraction at each level). Returns (t_s, J). An oracle for the switching solves: a
    1-D scan cannot stop at a stationary point the way SLSQP can."""
    ts = np.linspace(0.0, T_FINAL, grid)
    h = T_FINAL / steps
    first_u, then_u = (-U_MAX, U_MAX) if first == "lower" else (U_MAX, -U_MAX)
    x = np.tile(np.asarray(X0, float), (grid, 1))
    J = np.zeros(grid)
    for k in range(steps):
        w = np.clip((ts - k * h) / h, 0.0, 1.0)  # share of this step before the switch
        u = w * first_u + (1.0 - w) * then_u
        k1 = _F(0, x, u[:, None])
        k2 = _F(0, x + 0.5 * h * k1, u[:, None])
        k3 = _F(0, x + 0.5 * h * k2, u[:, None])
        k4 = _F(0, x + h * k3, u[:, None])
        xn = x + h / 6.0 * (k1 + 2 * k2 + 2 * k3 + k4)
        J += 0.5 * h * (_Lb(0, x, None) + _Lb(0, xn, None))
        x = xn
    best = int(np.argmin(J))
    return float(ts[best]), float(J[best])


def judge(results: dict[str, dict], j_star: float, *, rtol: float = 1e-6,
          scan_tol: float = 1e-3) -> None:
    """Give every run a ``verdict`` against the true optimum ``j_star`` (the one-switch
    bang-bang control from the lower level, Pontryagin-checked) and against each other:

    * ``switching-k-first``: a class that can represent the optimum (first level lower, or
      k >= 2: the first switch at t = 0) must reach J* (to ``rtol``); a higher J is a *local
      optimum*. The one class that cannot (one switch from the upper level) is judged against
      its own best, found by :func:`one_switch_scan` (to ``scan_tol``, the scan's grid error).
    * ``linear-w``: nodal controls approximate the bang-bang optimum from above; where the
      coarser node set is a subset of the finer (w_fine - 1 a multiple of w_coarse - 1) the finer
      J must not be higher; a J above a nested coarser one is a local optimum.
    * a run that did not converge is ``not converged``; J below J* would be a bug.
    """
    nodal = {int(k.split("-")[1]): r for k, r in results.items() if k.startswith("linear-")}
    for name, r in results.items():
        J = r["J"]
        r["excess_over_optimum_percent"] = 100.0 * (J - j_star) / j_star
        if not r["success"]:
            r["verdict"] = "not converged"
        elif J < j_star * (1 - rtol):
            r["verdict"] = "below the optimum (a bug)"
        elif name.startswith("switching-"):
            _, k, first = name.split("-")
            if first == "lower" or int(k) >= 2:
                r["verdict"] = "optimum" if J <= j_star * (1 + rtol) else "local optimum"
            else:
                ts, jc = r.get("class_optimum") or one_switch_scan(first)
                r["class_optimum"] = (ts, jc)
                r["verdict"] = (f"best of its class (t_s = {ts:.2f} s), which cannot reach J*"
                                if J <= jc * (1 + scan_tol) else
                                f"local optimum (its class reaches {jc:.4f} at t_s = {ts:.2f} "
                                "s)")
        else:
            w = int(name.split("-")[1])
            worse = [c for c, rc in nodal.items() if c < w and (w - 1) % (c - 1) == 0
                     and rc["success"] and J > rc["J"] * (1 + rtol)]
            r["verdict"] = (f"local optimum (above linear-{worse[0]})" if worse
                            else "approximation")


def transcriptions(nodes: int = 21) -> dict[str, dict]:
    """The ``nodes``-node problem three ways (casadi backend): single shooting, multiple
    shooting (10 segments) and Radau collocation with the same nodal controls on a 100-interval
    mesh; and collocation with a control value at every one of 160 mesh points (the
    continuous problem's optimum, 5.6497, approached from above)."""
    from musclesim.ocp import DirectCollocation
    from musclesim.ocp.multiple_shooting import MultipleShooting, solve_multiple_shooting

    p = build_problem(backend="casadi")
    po = ParameterOptimization(nodes=nodes, steps=400, scheme="rk4", tol=1e-11, verbose=False)
    runs = {
        f"single shooting, {nodes} nodes": lambda: solve(p, po),
        f"multiple shooting, {nodes} nodes, 10 segments":
            lambda: solve_multiple_shooting(p, MultipleShooting(segments=10, shooting=po)),
        f"radau collocation, {nodes} nodes, N=100": lambda: solve(p, DirectCollocation(
            intervals=100, control_nodes=nodes, tol=1e-10, verbose=False)),
        "radau collocation, N=160 (free controls)": lambda: solve(p, DirectCollocation(
            intervals=160, tol=1e-10, verbose=False)),
    }
    out = {}
    for name, fn in runs.items():
        sol = fn()
        out[name] = {"J": sol.J, "iterations": sol.nit, "wall_time": sol.wall_time,
                     "success": sol.success}
    return out


def main(argv: list[str] | None = None) -> None:
    import argparse
    import json

    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--json", action="store_true", help="print one JSON object")
    ap.add_argument("--verbose", action="store_true", help="print every iteration")
    ap.add_argument("--transcriptions", action="store_true",
                    help="the 21-node problem by single and multiple shooting and collocation")
    args = ap.parse_args(argv)
    if args.transcriptions:
        res = transcriptions()
        if args.json:
            print(json.dumps(res))
            return
        for name, r in res.items():
            print(f"{name:<48} J = {r['J']:.6f}  {r['iterations']:4d} it  "
                  f"{r['wall_time']:6.2f} s  {r['success']}")
        return
    out = study(verbose=args.verbose)
    if args.json:
        print(json.dumps(out))
        return
    print(f"{'parameterisation':<24} {'J':>12} {'vs J*':>9} {'iterations':>10} {'wall [s]':>9}"
          "  verdict")
    for name, r in out["results"].items():
        print(f"{name:<24} {r['J']:12.6f} {r['excess_over_optimum_percent']:+8.3f}% "
              f"{r['iterations']:10d} {r['wall_time']:9.2f}  {r['verdict']}")
    local = [n for n, r in out["results"].items() if r["verdict"].startswith("local")]
    if local:
        print(f"local optima (a higher J than the parameterisation can reach): "
              f"{', '.join(local)}")
    tru = out["true_optimum"]
    print(f"\nbest J found: {out['best']['J']:.6f} ({out['best']['parameterization']})")
    print(f"true optimum of the continuous problem: J* = {tru['J']:.6f}, bang-bang, "
          f"{tru['note']}")
    print(f"  Pontryagin check: costate lambda_2 changes sign at t = "
          f"{', '.join(f'{v:.3f}' for v in tru['costate_sign_changes'])} s")
    print(f"  nodal refinement approaches it from above "
          f"(81 nodes: {out['results']['linear-81']['J']:.6f})")
    j21 = out["results"]["linear-21"]["J"]
    print(f"paper (Leondes & Wu) J* = 5.86 is {tru['paper_excess_percent']:.1f} % above the "
          f"true optimum {tru['J']:.4f}, so it is not optimal; the 21-node optimum "
          f"({j21:.4f}; paper: 5.97) is {100 * (j21 - tru['J']) / tru['J']:.1f} % above it")


if __name__ == "__main__":
    main()
