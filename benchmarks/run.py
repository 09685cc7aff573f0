"""The performance benchmark of issue 5: one run, one machine, one table.

    python benchmarks/run.py                        # everything (several minutes)
    python benchmarks/run.py --quick                # 1 repeat, no Radau at 0.125 ms
    python benchmarks/run.py --skip-cmj-solve --json results/bench.json

1. time per ẋ = f(x, u): Pinocchio ``Model.rhs``, the casadi twin per Python call, the twin inside
   casadi (``rhs.map``: no Python), and compiled to C;
2. a 1.2 s countermovement-jump forward simulation (countermovement excitation, 0.5 ms steps
   unless stated): ``musclesim.integrate.simulate`` (Python loop over the compiled step),
   :class:`musclesim.integrate.fastsim.FastSimulator` in the casadi VM and with the C-compiled
   step, for
   the diagonal-W ROS2 and the exact-Jacobian ROS2; each with its error against Radau
   (rtol 1e-9, exact Jacobian) up to lift-off: COM height (max over the contact phase), jump
   height J = y + ẏ²/2g at lift-off, lift-off time;
3. the jump's step map on the compiled engine (evaluation, exact gradient, forward differences
   on SIMD lanes) as ratios to the lift-off stack it replaced (``benchmarks/jump_engines.py``,
   against ``benchmarks/baseline_liftoff.json``);
4. the Leondes–Wu solve (examples/leondes_wu.py), numpy and casadi backends;
5. the full CMJ solve (``musclesim.tasks.cmj.solve_cmj``) unless ``--skip-cmj-solve``;
6. the ratios between them.

Times are medians of ``--repeat`` runs after a warm-up; the core count and the load average
(before and after every section) are printed, since the machine may be shared.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
from bench_model import holding_excitation, table, time_per_call
from bench_ocp import _leondes_wu

import musclesim as ms
from musclesim.integrate.fastsim import FastSimulator, sample_excitation
from musclesim.integrate.reference import radau_reference
from musclesim.native.compiled import compilation_enabled, compile_function
from musclesim.ocp import ParameterOptimization, solve
from musclesim.tasks import cmj as C

T_SIM = 1.2
RESULTS: dict[str, Any] = {}


def median_time(fn: Callable[[], object], repeat: int) -> float:
    """Median wall time of ``repeat`` calls after one warm-up call, s."""
    fn()
    out = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        out.append(time.perf_counter() - t0)
    return statistics.median(out)


def load() -> str:
    a, b, c = os.getloadavg()
    return f"{a:.2f} {b:.2f} {c:.2f}"


def section(title: str) -> None:
    print(f"\n=== {title}   [load {load()}]", flush=True)


# ------------------------------------------------------------------ 1. rhs
def bench_rhs(model, repeat: int) -> None:
    section("1. time per rhs evaluation (standing state, u holding a = 0.05)")
    S = model.symbolic
    x0 = model.standing_state()
    u = np.full(model.nu, holding_excitation(model))
    number = 300
    t_pin = time_per_call(lambda: model.rhs(0.0, x0, u), repeat=repeat, number=number)
    t_call = time_per_call(lambda: S.rhs_numpy(0.0, x0, u), repeat=repeat, number=number)
    B = 2000
    Xb, Ub = np.repeat(x0[:, None], B, axis=1), np.repeat(u[:, None], B, axis=1)
    vm = S.rhs.map(B)
    t_vm = median_time(lambda: vm(Xb, Ub), repeat) / B
    rows = [["Model.rhs (Pinocchio ABA + numpy muscles), per Python call", f"{t_pin * 1e6:.2f}"],
            ["twin rhs_numpy (casadi SX Function), per Python call", f"{t_call * 1e6:.2f}"],
            ["twin rhs inside casadi (rhs.map(2000) / 2000), VM", f"{t_vm * 1e6:.2f}"]]
    RESULTS["rhs_us"] = {"pinocchio": 1e6 * t_pin, "twin_call": 1e6 * t_call,
                         "twin_vm": 1e6 * t_vm}
    if compilation_enabled():
        cm = compile_function(S.rhs).map(B)
        t_c = median_time(lambda: cm(Xb, Ub), repeat) / B
        rows.append(["twin rhs compiled to C (gcc -O2), inside casadi", f"{t_c * 1e6:.2f}"])
        RESULTS["rhs_us"]["twin_c"] = 1e6 * t_c
    table("time per rhs", ["rhs", "µs"], rows)


# ------------------------------------------------------------------ 2. forward simulation
def _com_metrics(model, traj, ref, ref_com) -> dict[str, float]:
    S = model.symbolic
    g = model.description.gravity
    k = len(traj.t) - 1  # last point is lift-off
    pos, vel = S.com.map(len(traj.t))(traj.x.T)
    pos, vel = np.asarray(pos), np.asarray(vel)
    com = pos[1, :k]
    err = np.abs(com - np.interp(traj.t[:k], ref.t[:-1], ref_com[:-1]))
    jump = pos[1, k] + vel[1, k] ** 2 / (2 * g)
    pr, vr = (np.asarray(v).ravel() for v in S.com(ref.x[-1]))
    jump_ref = pr[1] + vr[1] ** 2 / (2 * g)
    return {"com_mm": 1e3 * float(err.max()), "jump_mm": 1e3 * float(jump - jump_ref),
            "liftoff_ms": 1e3 * (traj.events["liftoff"] - ref.events["liftoff"]),
            "jump_height_m": float(jump)}


def bench_simulation(model, repeat: int, quick: bool) -> None:
    section(f"2. {T_SIM} s countermovement-jump forward simulation")
    x0 = model.standing_state()
    prof = C.countermovement_profile(model)
    t0 = time.perf_counter()
    ref = radau_reference(model, x0, prof, T_SIM, t_eval=np.linspace(0, T_SIM, 9601),
                          rtol=1e-9, breakpoints=(0.30, 0.34, 0.35, 0.39))
    t_radau = time.perf_counter() - t0
    ref_com = np.asarray(model.symbolic.com.map(len(ref.t))(ref.x.T)[0])[1]
    print(f"   reference: Radau rtol 1e-9, exact Jacobian: {t_radau:.1f} s, "
          f"{int(ref.extra['nfev'][0])} rhs + {int(ref.extra['njev'][0])} Jacobians, lift-off "
          f"at {ref.events['liftoff']:.5f} s; grid steps past lift-off are computed but "
          f"discarded (no flight phase)")
    rows, out = [], []
    N05 = int(round(T_SIM / 5e-4))
    grid = np.arange(N05 + 1) * (T_SIM / N05)
    U05 = sample_excitation(prof, grid, model.nu)
    t_sample = median_time(lambda: sample_excitation(prof, grid, model.nu), repeat)

    def add(name: str, dt: float, wall: float, traj) -> None:
        m = _com_metrics(model, traj, ref, ref_com)
        rec = {"name": name, "dt_ms": 1e3 * dt, "wall_ms": 1e3 * wall, **m}
        out.append(rec)
        rows.append([name, f"{dt * 1e3:.3f}", f"{wall * 1e3:.1f}", f"{m['com_mm']:.3f}",
                     f"{m['jump_mm']:+.3f}", f"{m['liftoff_ms']:+.3f}"])

    t_py = median_time(lambda: ms.simulate(model, x0, prof, T_SIM, dt=5e-4,
                                           stop_at_liftoff=False), max(1, repeat // 2))
    add("ms.simulate, Python loop (rosenbrock)", 5e-4, t_py,
        ms.simulate(model, x0, prof, T_SIM, dt=5e-4))
    cases = [("FastSimulator, casadi VM (rosenbrock)", "rosenbrock", 5e-4, False),
             ("FastSimulator, C step (rosenbrock)", "rosenbrock", 5e-4, True),
             ("FastSimulator, C step (rosenbrock)", "rosenbrock", 2.5e-4, True),
             ("FastSimulator, C step (rosenbrock)", "rosenbrock", 1.25e-4, True),
             ("FastSimulator, C step (rosenbrock-exact)", "rosenbrock-exact", 1e-3, True),
             ("FastSimulator, C step (rosenbrock-exact)", "rosenbrock-exact", 5e-4, True),
             ("FastSimulator, C step (rosenbrock-exact)", "rosenbrock-exact", 2.5e-4, True)]
    if quick:
        cases = [c for c in cases if c[2] != 1.25e-4]
    for name, scheme, dt, comp in cases:
        if comp and not compilation_enabled():
            continue
        sim = FastSimulator.for_step(model, T_SIM, dt, scheme=scheme, compile=comp)
        N = sim.steps
        U = U05 if N == N05 else sample_excitation(prof, np.arange(N + 1) * (T_SIM / N),
                                                   model.nu)
        wall = median_time(lambda sim=sim, U=U: sim(x0, U, T_SIM), repeat)
        add(name, dt, wall, sim.simulate(x0, U, T_SIM))
    table(f"{T_SIM} s of motion (the full grid; errors up to lift-off vs Radau), median of "
          f"{repeat}", ["simulation", "dt ms", "wall ms", "COM err mm", "jump err mm",
                        "lift-off err ms"], rows)
    print(f"   FastSimulator takes grid controls (nu, N+1); sampling the Python excitation "
          f"callable at the {N05 + 1} grid points costs another {t_sample * 1e3:.1f} ms "
          f"(ms.simulate's wall includes its per-step calls).")
    RESULTS["simulation"] = {"radau_s": t_radau, "liftoff_s": ref.events["liftoff"],
                             "excitation_sampling_ms": 1e3 * t_sample, "runs": out}


# ------------------------------------------------------------------ 3. gradients
def bench_jump_engines(repeat: int) -> None:
    """The jump's shooting map on the generic step-map engine (evaluation, exact gradient, lane
    FD) as ratios to the lift-off stack it replaced: ``benchmarks/jump_engines.py``."""
    section("3. one gradient of the jump's step map (169 variables, 4200 steps) vs the old "
            "lift-off stack")
    if not compilation_enabled():
        print("   no C compiler: skipped")
        return
    from jump_engines import main as jump_main

    RESULTS["jump_engines"] = jump_main(["--skip-solve", "--repeat", str(repeat)])


def bench_leondes_wu(repeat: int) -> None:
    section("4. Leondes-Wu, 21 linear nodes (examples/leondes_wu.py)")
    lw = _leondes_wu()
    rows, out = [], {}
    for name, prob, kw in (("numpy, SLSQP, batched forward FD", lw.build_problem(), {}),
                           ("casadi, SLSQP, exact gradient", lw.build_problem(backend="casadi"),
                            {"gradient": "exact"})):
        method = ParameterOptimization(nodes=21, tol=1e-10, verbose=False, **kw)
        sol = solve(prob, method)
        wall = median_time(lambda prob=prob, method=method: solve(prob, method), repeat)
        out[name] = {"J": sol.J, "nit": sol.nit, "nfev": sol.nfev, "ngev": sol.ngev,
                     "wall_s": wall}
        rows.append([name, f"{sol.J:.6f}", sol.nit, sol.nfev, sol.ngev, f"{wall:.3f}"])
    table("Leondes-Wu solve (median wall)", ["configuration", "J", "nit", "nfev", "ngev",
                                             "wall s"], rows)
    RESULTS["leondes_wu"] = out


# ------------------------------------------------------------------ 5. CMJ solve
def bench_cmj_solve(model, skip: bool) -> None:
    section("5. full CMJ solve (musclesim.tasks.cmj.solve_cmj)")
    if skip:
        print("   skipped (--skip-cmj-solve)")
        RESULTS["cmj_solve"] = {"skipped": True}
        return
    if not hasattr(C, "solve_cmj"):
        print("   musclesim.tasks.cmj.solve_cmj does not exist yet: not measured")
        RESULTS["cmj_solve"] = {"available": False}
        return
    from profile_solve import profiled_solve
    from profile_solve import table as profile_table

    res, profile = profiled_solve(model)  # solve_cmj with a stopwatch on each part
    wall = profile["wall_s"]
    sol = res.solution
    stages = getattr(res, "stages", [])
    nit = sum(int(s.get("iterations", 0)) for s in stages) or int(sol.nit)
    nfev = sum(int(s.get("function_evaluations", 0)) for s in stages) or int(sol.nfev)
    ngev = sum(int(s.get("gradient_evaluations", 0)) for s in stages) or int(sol.ngev)
    rec = {"wall_s": wall, "success": bool(sol.success), "J_m": -float(sol.J),
           "tf_s": float(sol.tf), "iterations": nit, "function_evaluations": nfev,
           "gradient_evaluations": ngev, "max_violation": float(sol.max_violation),
           "stages": stages, "profile": profile}
    table("CMJ solve", ["wall s", "success", "COM height reached m", "t_f s", "iterations",
                        "evaluations", "gradients", "max violation"],
          [[f"{wall:.1f}", rec["success"], f"{rec['J_m']:.4f}", f"{rec['tf_s']:.4f}", nit,
            nfev, ngev, f"{rec['max_violation']:.2e}"]])
    for s in stages:
        print(f"   stage {s.get('stage')}: {s.get('nodes')} nodes, {s.get('steps')} steps, "
              f"{s.get('iterations')} it, {s.get('wall_time_s', 0):.1f} s, "
              f"J = {s.get('J_m', float('nan')):.4f} m")
    print("   where the time goes (benchmarks/profile_solve.py):")
    print("\n".join("   " + line for line in profile_table(profile).splitlines()))
    RESULTS["cmj_solve"] = rec


# ------------------------------------------------------------------ 6. ratios
def ratios() -> None:
    section("6. ratios")
    rows = []
    r = RESULTS
    if "rhs_us" in r:
        rows.append(["Pinocchio rhs call / twin rhs inside casadi",
                     r["rhs_us"]["pinocchio"] / r["rhs_us"]["twin_vm"]])
        if "twin_c" in r["rhs_us"]:
            rows.append(["twin rhs VM / compiled C",
                         r["rhs_us"]["twin_vm"] / r["rhs_us"]["twin_c"]])
    if "simulation" in r:
        runs = {(x["name"], round(x["dt_ms"], 4)): x for x in r["simulation"]["runs"]}
        py = runs.get(("ms.simulate, Python loop (rosenbrock)", 0.5))
        vm = runs.get(("FastSimulator, casadi VM (rosenbrock)", 0.5))
        c = runs.get(("FastSimulator, C step (rosenbrock)", 0.5))
        ce = runs.get(("FastSimulator, C step (rosenbrock-exact)", 0.5))
        if py and c:
            rows.append(["1.2 s simulation: ms.simulate / FastSimulator C",
                         py["wall_ms"] / c["wall_ms"]])
        if vm and c:
            rows.append(["1.2 s simulation: FastSimulator VM / C", vm["wall_ms"] / c["wall_ms"]])
        if c and ce:
            rows.append(["jump-height error at 0.5 ms: diagonal W / exact Jacobian",
                         abs(c["jump_mm"]) / max(abs(ce["jump_mm"]), 1e-12)])
    for row in r.get("jump_engines", {}).get("ratios", []):
        rows.append([f"step map / lift-off stack ({row['point'][:18]}): {row['quantity']}",
                     row["ratio"]])
    if "leondes_wu" in r and "cmj_solve" in r and "wall_s" in r["cmj_solve"]:
        lw = r["leondes_wu"]["numpy, SLSQP, batched forward FD"]["wall_s"]
        rows.append(["CMJ solve / Leondes-Wu solve (numpy)", r["cmj_solve"]["wall_s"] / lw])
    table("ratios", ["ratio", "value"], [[a, f"{b:.2f}"] for a, b in rows])
    RESULTS["ratios"] = {a: float(b) for a, b in rows}


def main(argv: list[str] | None = None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--json", type=Path, help="write all figures to this JSON file")
    ap.add_argument("--quick", action="store_true", help="1 repeat, fewer cases")
    ap.add_argument("--repeat", type=int, default=None, help="repeats per timing (default 5)")
    ap.add_argument("--steps", type=int, default=None,
                    help="shooting steps for the gradients (default: the CMJ method's)")
    ap.add_argument("--skip-cmj-solve", action="store_true")
    ap.add_argument("--no-compile", action="store_true",
                    help="shooting in the casadi VM (default: the CMJ method's own setting)")
    ap.add_argument("--only", default="123456", help="sections to run, e.g. 23")
    args = ap.parse_args(argv)
    repeat = args.repeat or (1 if args.quick else 5)
    del args.steps  # the jump map is timed at its default 4200 steps (jump_engines.py)
    try:
        affinity = len(os.sched_getaffinity(0))
    except AttributeError:
        affinity = os.cpu_count()
    print(f"musclesim benchmark: {platform.node()}, {os.cpu_count()} cores ({affinity} usable), "
          f"load {load()}, Python {platform.python_version()}, casadi "
          f"{__import__('casadi').__version__}, C compilation "
          f"{'on' if compilation_enabled() else 'off'}")
    RESULTS["machine"] = {"cpu_count": os.cpu_count(), "usable_cpus": affinity,
                          "load_start": os.getloadavg(), "python": platform.python_version(),
                          "argv": sys.argv[1:], "repeat": repeat}
    model = ms.load_model()
    t0 = time.perf_counter()
    if "1" in args.only:
        bench_rhs(model, repeat)
    if "2" in args.only:
        bench_simulation(model, repeat, args.quick)
    if "3" in args.only:
        bench_jump_engines(repeat)
    if "4" in args.only:
        bench_leondes_wu(repeat)
    if "5" in args.only:
        bench_cmj_solve(model, args.skip_cmj_solve)
    if "6" in args.only:
        ratios()
    RESULTS["machine"]["load_end"] = os.getloadavg()
    RESULTS["machine"]["total_s"] = time.perf_counter() - t0
    print(f"\ntotal {RESULTS['machine']['total_s']:.0f} s, load {load()}")
    if args.json:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps(RESULTS, indent=1, default=float))
        print(f"wrote {args.json}")
    return RESULTS


if __name__ == "__main__":
    main()
