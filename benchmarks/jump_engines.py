"""The generic step-map engine on the jump against the lift-off stack it replaced (issue 11).

    python benchmarks/jump_engines.py [--repeat 5] [--skip-solve]

At the two points of ``benchmarks/baseline_liftoff.json`` (the stage-1 countermovement guess on
T = 1 s, and the same excitations resampled over T = 1.1 t_lo) it times, on the compiled engine:
one evaluation (forward C sweep stopped at lift-off), the exact gradient (reverse sweep with the
forward states reused, as SLSQP calls it; and forward + reverse), forward differences on SIMD
lanes (8 lanes, 2 threads), and the full CMJ solve; and prints each as a ratio to the baseline
numbers, which were measured by ``benchmarks/run.py`` on the old ``tasks/liftoff.py`` stack on
this machine (see the file's "source"). Ratios > 1 are slower. Medians of ``--repeat`` runs.
"""

from __future__ import annotations

import argparse
import json
import statistics
import time
from pathlib import Path

import numpy as np

import musclesim as ms
from musclesim.ocp import Adjoint, ForwardDifferences
from musclesim.ocp.continuation import resample_nodes
from musclesim.ocp.evaluation import Evaluator
from musclesim.ocp.gradients import BatchRunner
from musclesim.ocp.transcription import transcribe
from musclesim.tasks import cmj as C

BASELINE = json.loads((Path(__file__).parent / "baseline_liftoff.json").read_text())


def median_ms(fn, repeat: int) -> float:
    fn()  # warm-up
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return 1e3 * statistics.median(times)


def point(model, z: np.ndarray, repeat: int) -> dict[str, float]:
    cmj = C.build_problem(model).with_horizon(float(z[-1]))
    meth = C.method(model, nodes=21, steps=C.DEFAULT_STEPS, verbose=False, engine="compiled")
    _t = transcribe(cmj.problem, meth)
    _, sh = _t.layout, _t.shooting
    out = {"J": -float(sh.evaluate(z[None, :]).J[0])}

    def fresh_eval():
        sh._last = None
        sh.evaluate(z[None, :])

    def reused_exact():
        sh.exact(z)

    def fresh_exact():
        sh._last = None
        sh.exact(z)

    out["evaluation_ms"] = median_ms(fresh_eval, repeat)
    sh.evaluate(z[None, :])
    out["exact_reused_ms"] = median_ms(reused_exact, repeat)
    out["exact_forward_reverse_ms"] = median_ms(fresh_exact, repeat)
    lanes = C.method(model, nodes=21, steps=C.DEFAULT_STEPS, verbose=False, engine="compiled",
                     gradient=ForwardDifferences(lanes=8))
    _t = transcribe(cmj.problem, lanes)
    tr, shl = _t.layout, _t.shooting

    def lane_fd():
        Evaluator(tr, shl, BatchRunner(shl), np.ones(tr.nz)).gradient(z)

    out["lane_fd_2threads_ms"] = median_ms(lane_fd, repeat)
    g_ex = sh.exact(z)[2]
    g_fd = Evaluator(tr, shl, BatchRunner(shl), np.ones(tr.nz)).gradient(z)[0]
    out["lane_fd_rel_dev_from_exact"] = float(np.linalg.norm(g_fd - g_ex) / np.linalg.norm(g_ex))
    assert isinstance(meth.gradient, Adjoint)
    return out


def main(argv: list[str] | None = None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=5)
    ap.add_argument("--skip-solve", action="store_true")
    ap.add_argument("--json", type=Path)
    args = ap.parse_args(argv)
    model = ms.load_model()
    z1 = C.countermovement_guess(model, 21, 1.0)
    t_lo = C.build_problem(model)  # noqa: F841 - builds the standing state once
    res: dict = {"baseline_source": BASELINE["source"], "points": {}}
    names = list(BASELINE["points"])
    cmj = C.build_problem(model).with_horizon(1.0)
    meth = C.method(model, nodes=21, steps=C.DEFAULT_STEPS, verbose=False, engine="compiled")
    _t = transcribe(cmj.problem, meth)
    _, sh = _t.layout, _t.shooting
    t1 = sh.event_time(z1)
    z2 = resample_nodes(z1, model.nu, 21, 1.0, 1.1 * t1, 21)
    rows = []
    for name, z in zip(names, (z1, z2), strict=True):
        new = point(model, z, args.repeat)
        old = BASELINE["points"][name]
        res["points"][name] = new
        for key in ("evaluation_ms", "exact_reused_ms", "exact_forward_reverse_ms",
                    "lane_fd_2threads_ms"):
            rows.append((name, key, old[key], new[key], new[key] / old[key]))
        print(f"{name}: J new {new['J']:.10f} m, baseline {old['J']:.10f} m; lane FD vs exact "
              f"{new['lane_fd_rel_dev_from_exact']:.1e}")
    if not args.skip_solve:
        t0 = time.perf_counter()
        r = C.solve_cmj(model, verbose=False)
        wall = time.perf_counter() - t0
        res["cmj_solve"] = {"wall_s": wall, "J_m": -float(r.solution.J),
                            "iterations": int(r.solution.nit)}
        old = BASELINE["cmj_solve"]
        rows.append(("CMJ solve", "wall_s", old["wall_s"], wall, wall / old["wall_s"]))
        print(f"CMJ solve: J {-r.solution.J:.4f} m ({r.solution.nit} iterations) vs baseline "
              f"{old['J_m']:.4f} m ({old['iterations']} iterations)")
    print(f"\n{'point':28s} {'quantity':26s} {'baseline':>10s} {'generic':>10s} {'ratio':>7s}")
    for name, key, old_v, new_v, ratio in rows:
        print(f"{name[:28]:28s} {key:26s} {old_v:10.1f} {new_v:10.1f} {ratio:7.2f}")
    res["ratios"] = [{"point": n, "quantity": k, "baseline": o, "generic": v, "ratio": q}
                     for n, k, o, v, q in rows]
    if args.json:
        args.json.write_text(json.dumps(res, indent=1))
    return res


if __name__ == "__main__":
    main()
