"""The three transcriptions side by side: iterations, time per iteration, the optimum.

    python benchmarks/transcriptions.py            # Leondes-Wu (seconds)
    python benchmarks/transcriptions.py --jump     # + the jump: collocation N=40 -> 100
                                                   #   (21 nodes) from a generic start,
                                                   #   multiple shooting from it

Leondes-Wu (examples/leondes_wu.py, casadi backend): single shooting (21 linear nodes, RK4,
400 steps, SLSQP), multiple shooting of the same parameterisation (10 segments, SLSQP), Radau
collocation (N = 20 linear, i.e. the same 21 nodal values, and N = 160). The jump: the first
generic start of examples/cmj_collocation.py on its meshes (each stage's iterations and time
per iteration), then multiple shooting seeded from it, as in ``make demo``. Run it alone on
the machine: the times are wall-clock.
"""

from __future__ import annotations

import argparse
import importlib.util
import os
import platform
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def _row(name: str, sol, wall: float) -> str:
    per = wall / max(sol.nit, 1)
    return (f"{name:44s} J = {sol.J:12.7f}  {sol.nit:5d} it  {wall:8.2f} s  "
            f"{1e3 * per:8.1f} ms/it  {'ok' if sol.success else 'FAILED: ' + sol.message}")


def leondes_wu() -> None:
    from musclesim.ocp import DirectCollocation, ParameterOptimization, solve
    from musclesim.ocp.multiple_shooting import MultipleShooting, solve_multiple_shooting

    spec = importlib.util.spec_from_file_location("lw", ROOT / "examples" / "leondes_wu.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    p = mod.build_problem(backend="casadi")
    po = ParameterOptimization(nodes=21, steps=400, scheme="rk4", verbose=False, tol=1e-10)
    runs = [("single shooting (21 nodes, 400 RK4 steps)", lambda: solve(p, po)),
            ("multiple shooting (same, 10 segments)",
             lambda: solve_multiple_shooting(p, MultipleShooting(segments=10, shooting=po))),
            ("radau collocation N=20 (21 nodal values)",
             lambda: solve(p, DirectCollocation(intervals=20, verbose=False, tol=1e-10))),
            ("radau collocation N=160",
             lambda: solve(p, DirectCollocation(intervals=160, verbose=False, tol=1e-10)))]
    print("Leondes-Wu (true optimum 5.6497; 21 linear nodes: 5.9886)")
    for name, fn in runs:
        t0 = time.perf_counter()
        sol = fn()
        print(_row(name, sol, time.perf_counter() - t0))


def jump(meshes: tuple[int, ...], nodes: int | None) -> None:
    import musclesim as ms
    from musclesim.tasks.cmj import collocation as CC

    model = ms.load_model()
    t0 = time.perf_counter()
    res = CC.solve_collocation(model, CC.generic_guess(model, "rest", tf=1.0, level=0.5),
                               meshes=meshes, verify=False, control_nodes=nodes)
    wall = time.perf_counter() - t0
    for st in res.stages:
        print(f"    radau N={st['intervals']:<4d} {st['iterations']:5d} it  "
              f"{st['wall_time_s']:7.1f} s  "
              f"{1e3 * st['wall_time_s'] / max(st['iterations'], 1):7.1f} ms/it  "
              f"{100 * st['jump_height_m']:.2f} cm, lift-off {st['tf_s']:.3f} s")
    sol = res.solution
    label = f"jump: radau N={'->'.join(map(str, meshes))}" + (f", {nodes} nodes" if nodes else "")
    total = sum(st["iterations"] for st in res.stages)
    print(_row(label, sol, wall) + f"  (all stages: {total} it)")
    print(f"    {100 * res.jump_height:.2f} cm, lift-off {sol.tf:.3f} s")
    t0 = time.perf_counter()
    ms_sol, _, cmj = CC.confirm_by_multiple_shooting(model, res)
    wall = time.perf_counter() - t0
    print(_row("jump: multiple shooting K=12 seeded from it", ms_sol, wall))
    print(f"    {100 * (-ms_sol.J - cmj.standing_com_height):.2f} cm, lift-off "
          f"{ms_sol.tf:.3f} s; {ms_sol.message}")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--jump", action="store_true", help="also the jump (minutes)")
    ap.add_argument("--meshes", default="40,100",
                    help="the jump's collocation meshes in turn (default 40,100: the demo's)")
    ap.add_argument("--nodes", type=int, default=21,
                    help="nodal excitation values per muscle (default the paper's 21; 0: a "
                         "value at every mesh point)")
    args = ap.parse_args()
    print(f"{platform.processor() or platform.machine()}, {os.cpu_count()} cores, load "
          f"{os.getloadavg()[0]:.2f}")
    leondes_wu()
    if args.jump:
        jump(tuple(int(v) for v in args.meshes.split(",")), args.nodes or None)


if __name__ == "__main__":
    main()
