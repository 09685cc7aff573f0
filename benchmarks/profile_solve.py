"""Where the jump solve's time goes: ``musclesim.tasks.cmj.solve_cmj`` with a stopwatch on each
part (no profiler, so the wall time is the real one).

    python benchmarks/profile_solve.py [--json out.json]

Parts: building each stage's transcription (step map, control map, kernels loaded or compiled),
the forward sweeps (evaluations of J and c), the reverse sweeps with the control map's adjoint
(exact gradients), SLSQP's own QP work, the acceptance checks after the solve (Radau
re-simulation and the audit), and the rest (Python: the NLP wrapper, constraint assembly, the
evaluation cache, scaling). Per stage: iterations, evaluations and gradients per iteration,
wall time. ``benchmarks/run.py`` prints the same table in its section 5.
"""

from __future__ import annotations

import argparse
import json
import time
from collections import defaultdict
from contextlib import ExitStack, contextmanager
from pathlib import Path

PARTS = ("transcription", "evaluation (forward sweeps)", "gradient (reverse sweeps)",
         "SLSQP (QP subproblems)", "checks (Radau, audit)")


@contextmanager
def _stopwatch(owner, name: str, bucket: str, totals: dict, counts: dict):
    original = getattr(owner, name)

    def timed(*args, **kwargs):
        t0 = time.perf_counter()
        try:
            return original(*args, **kwargs)
        finally:
            totals[bucket] += time.perf_counter() - t0
            counts[bucket] += 1

    setattr(owner, name, timed)
    try:
        yield
    finally:
        setattr(owner, name, original)


def profiled_solve(model=None, **kw):
    """(result, report): ``solve_cmj(model, verbose=False, **kw)`` and a dict with the wall time,
    seconds and calls per part (:data:`PARTS`, plus "other (Python)") and the stage records."""
    import importlib

    import scipy.optimize._slsqp_py as slsqp_py

    from musclesim.native.sweeps import StepSweeps
    from musclesim.ocp.stepmap import ControlMap
    from musclesim.tasks import cmj as C
    from musclesim.tasks.cmj import strategy

    solve_mod = importlib.import_module("musclesim.ocp.solve")  # the module, not the function
    totals: dict[str, float] = defaultdict(float)
    counts: dict[str, int] = defaultdict(int)
    with ExitStack() as stack:
        for owner, name, bucket in (
                (solve_mod, "transcribe", PARTS[0]),
                (StepSweeps, "forward", PARTS[1]),
                (StepSweeps, "reverse", PARTS[2]),
                (ControlMap, "vjp", PARTS[2]),
                (slsqp_py, "slsqp", PARTS[3]),
                (strategy, "checked", PARTS[4])):
            stack.enter_context(_stopwatch(owner, name, bucket, totals, counts))
        t0 = time.perf_counter()
        result = C.solve_cmj(model, verbose=False, **kw)
        wall = time.perf_counter() - t0
    parts = {p: {"s": totals[p], "calls": counts[p]} for p in PARTS}
    parts["other (Python)"] = {"s": wall - sum(totals.values()), "calls": 0}
    stages = []
    for st in result.stages:
        it = max(int(st["iterations"]), 1)
        stages.append({"stage": st["stage"], "iterations": int(st["iterations"]),
                       "evaluations_per_iteration": st["function_evaluations"] / it,
                       "gradients_per_iteration": st["gradient_evaluations"] / it,
                       "wall_s": float(st["wall_time_s"]),
                       "jump_height_m": float(st["jump_height_m"]), "tf_s": float(st["tf_s"])})
    return result, {"wall_s": wall, "parts": parts, "stages": stages}


def table(report: dict) -> str:
    """The report as text: parts with seconds, share and calls; then the stages."""
    wall = report["wall_s"]
    lines = [f"solve_cmj: {wall:.1f} s", f"{'part':32s} {'s':>7s} {'share':>6s} {'calls':>6s}"]
    for name, p in report["parts"].items():
        calls = str(p["calls"]) if p["calls"] else ""
        lines.append(f"{name:32s} {p['s']:7.2f} {100 * p['s'] / wall:5.1f}% {calls:>6s}")
    lines.append(f"{'stage':10s} {'it':>5s} {'eval/it':>8s} {'grad/it':>8s} {'wall s':>7s} "
                 f"{'height cm':>9s} {'t_lo s':>7s}")
    for st in report["stages"]:
        lines.append(f"{st['stage']:10s} {st['iterations']:5d} "
                     f"{st['evaluations_per_iteration']:8.2f} {st['gradients_per_iteration']:8.2f}"
                     f" {st['wall_s']:7.2f} {100 * st['jump_height_m']:9.2f} {st['tf_s']:7.3f}")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--json", type=Path, help="write the report here")
    args = ap.parse_args(argv)
    _, report = profiled_solve()
    print(table(report))
    if args.json:
        args.json.write_text(json.dumps(report, indent=2) + "\n", encoding="utf-8")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
