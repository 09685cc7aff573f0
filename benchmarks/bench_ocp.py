"""Benchmarks of the parameter-optimisation method (musclesim.ocp).

    python benchmarks/bench_ocp.py            # full table
    python benchmarks/bench_ocp.py --quick    # fewer repetitions, no 8000-step case

1. Leondes-Wu, 21 linear nodes: wall time and evaluation counts per backend / NLP.
2. Cost of one gradient in units of one forward integration (same problem): serial finite
   differences, batched (vectorised) finite differences, a process pool, casadi finite
   differences (Function.map) and casadi algorithmic differentiation.
3. Scale: a synthetic 24-state, 8-control stiff-ish system (activation, fibre and joint states,
   the size of the jumping problem): 21 nodes x 8 + t_f = 169 variables, 2000 and 8000 steps;
   one evaluation and one exact gradient on the casadi backend.
"""

from __future__ import annotations

import argparse
import importlib.util
import os
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np

from musclesim.ocp import FreeFinalTime, ParameterOptimization, Problem, solve
from musclesim.ocp.evaluation import Evaluator
from musclesim.ocp.gradients import BatchRunner
from musclesim.ocp.scaling import Scaling
from musclesim.ocp.transcription import transcribe

ROOT = Path(__file__).resolve().parents[1]


def _leondes_wu():
    spec = importlib.util.spec_from_file_location("leondes_wu", ROOT / "examples" / "leondes_wu.py")
    mod = importlib.util.module_from_spec(spec)
    sys.modules["leondes_wu"] = mod
    spec.loader.exec_module(mod)
    return mod


def synthetic_muscle_problem(seed: int = 0) -> Problem:
    """24 states (4 joint angles, 4 velocities, 8 activations, 8 fibre lengths), 8 controls."""
    import casadi as ca

    M = ca.DM(np.random.default_rng(seed).uniform(-0.05, 0.05, (8, 4)))

    def f(t, x, u):
        q, qd, a, lm = x[0:4], x[4:8], x[8:16], x[16:24]
        adot = (u - a) / (0.01 + 0.04 * a)  # activation time constants 10-50 ms
        lt = 1.0 + M @ q - 0.5 * lm
        ft = 50.0 * ca.log(1 + ca.exp(200.0 * (lt - 0.7))) / 200.0  # smooth stiff tendon
        fa = a * ca.exp(-((lm - 1.0) ** 2) / 0.2)
        lmdot = 10.0 * (fa - ft) / (0.1 + a)
        qdd = M.T @ ft - 2.0 * qd - 5.0 * q
        return ca.vertcat(qd, qdd, adot, lmdot)

    return Problem(
        dynamics=f, x0=np.r_[np.zeros(8), np.full(8, 0.05), np.ones(8)],
        state_names=[f"s{i}" for i in range(24)], control_names=[f"u{i}" for i in range(8)],
        final_time=FreeFinalTime(lower=0.3, upper=2.0, guess=1.0),
        terminal_cost=lambda tf, xf: -xf[0] - 0.1 * xf[4],
        terminal_inequality=lambda tf, xf: ca.vertcat(xf[1] - 0.5, -xf[2] - 0.5),
        path_state_inequality=lambda t, x: x[0:4] - 1.0,
        control_bounds=(np.full(8, 0.01), np.ones(8)), backend="casadi", name="synthetic-24",
    )


def _best(fn, repeat: int) -> float:
    out = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        out.append(time.perf_counter() - t0)
    return min(out)


def _gradient_cost(problem, method, z, repeat: int) -> tuple[float, float]:
    """(seconds per forward integration, seconds per gradient), cache bypassed."""
    _t = transcribe(problem, method)
    tr, sh = _t.layout, _t.shooting
    D = Scaling.variables(tr.lb, tr.ub, z, method.scaling)
    runner = BatchRunner(sh, method.executor)

    def one_eval():
        sh.evaluate(z[None, :])

    def one_grad():
        Evaluator(tr, sh, runner, D).gradient(z / D)

    one_eval()
    one_grad()
    return _best(one_eval, repeat), _best(one_grad, repeat)


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true")
    args = ap.parse_args(argv)
    rep = 2 if args.quick else 5
    lw = _leondes_wu()
    ncpu = os.cpu_count() or 1
    print(f"os.cpu_count() = {ncpu}\n")

    print("1. Leondes-Wu, 21 linear nodes")
    print(f"{'configuration':<44} {'J':>10} {'nit':>5} {'nfev':>5} {'ngev':>5} "
          f"{'integr.':>8} {'wall s':>7}")
    runs = [
        ("numpy, SLSQP, forward FD, batched", lw.build_problem(), {}),
        ("numpy, SLSQP, forward FD, serial", lw.build_problem(batched=False), {}),
        ("casadi, SLSQP, exact gradient", lw.build_problem(backend="casadi"),
         {"gradient": "exact"}),
        ("casadi, IPOPT, exact gradient", lw.build_problem(backend="casadi"),
         {"gradient": "exact", "nlp": "ipopt"}),
    ]
    for name, prob, kw in runs:
        sol = solve(prob, ParameterOptimization(nodes=21, tol=1e-10, verbose=False, **kw))
        print(f"{name:<44} {sol.J:10.6f} {sol.nit:5d} {sol.nfev:5d} {sol.ngev:5d} "
              f"{sol.integrations:8d} {sol.wall_time:7.2f}")

    print("\n2. One gradient (22 variables' worth: 21 nodes) in units of one forward integration")
    print(f"{'configuration':<44} {'1 eval ms':>10} {'1 grad ms':>10} {'ratio':>7}")
    z = np.linspace(-0.7, 0.7, 21)
    cases = [
        ("numpy serial, forward FD", lw.build_problem(batched=False), {}),
        ("numpy batched, forward FD", lw.build_problem(), {}),
        ("numpy serial, central FD", lw.build_problem(batched=False), {"gradient": "central"}),
        ("numpy batched, central FD", lw.build_problem(), {"gradient": "central"}),
        ("casadi map, forward FD", lw.build_problem(backend="casadi"), {}),
        ("casadi, exact (AD)", lw.build_problem(backend="casadi"), {"gradient": "exact"}),
    ]
    for name, prob, kw in cases:
        te, tg = _gradient_cost(prob, ParameterOptimization(nodes=21, verbose=False, **kw), z, rep)
        print(f"{name:<44} {1e3 * te:10.2f} {1e3 * tg:10.2f} {tg / te:7.1f}")
    with ProcessPoolExecutor(max_workers=ncpu) as pool:
        m = ParameterOptimization(nodes=21, executor=pool, verbose=False)
        te, tg = _gradient_cost(lw.build_problem(batched=False), m, z, rep)
        print(f"{f'process pool ({ncpu} workers), serial FD':<44} {1e3 * te:10.2f} "
              f"{1e3 * tg:10.2f} {tg / te:7.1f}")

    print("\n3. Scale: synthetic 24-state / 8-control system, 169 variables (casadi backend)")
    print(f"{'steps':>6} {'path mode':>9} {'nc':>5} {'build s':>8} {'1 eval s':>9} "
          f"{'exact grad s':>13} {'ratio':>6}")
    prob = synthetic_muscle_problem()
    zbig = np.r_[np.full(168, 0.3), 1.0]
    for steps in (2000,) if args.quick else (2000, 8000):
        for mode in ("integral", "nodes"):
            m = ParameterOptimization(nodes=21, steps=steps, gradient="exact",
                                      path_constraints=mode, path_points=50, verbose=False)
            t0 = time.perf_counter()
            _t = transcribe(prob, m)
            tr, sh = _t.layout, _t.shooting
            tb = time.perf_counter() - t0
            sh.exact(zbig)
            te = _best(lambda sh=sh: sh.evaluate(zbig[None, :]), rep)
            tg = _best(lambda sh=sh: sh.exact(zbig), max(1, rep // 2))
            print(f"{steps:6d} {mode:>9} {tr.nc:5d} {tb:8.2f} {te:9.4f} {tg:13.3f} "
                  f"{tg / te:6.1f}")


if __name__ == "__main__":
    main()
