"""The countermovement jump's optimum found by direct collocation and confirmed by multiple
shooting (two transcriptions of the same jump, several starts).

    python examples/cmj_collocation.py                      # 1 generic start, then confirmation
    python examples/cmj_collocation.py --starts 3           # the spread over generic starts
    python examples/cmj_collocation.py --meshes 50,100      # the collocation meshes in turn
    python examples/cmj_collocation.py --nodes 0            # a control value at every mesh point
    python examples/cmj_collocation.py --single-shooting results/cmj   # + examples/cmj.py's jump

1. Radau collocation (``musclesim.ocp.collocation``) of the smoothed model from guesses that
   know nothing of jumping (standing still with constant excitations; a down-up posture
   sweep), on coarse to fine meshes, each verified interval by interval with the exact model;
   the excitations are the paper's 21 nodal values per muscle, linear in between (Eq. 23;
   ``--nodes``), so that the second transcription below has the same parameterisation.
2. Multiple shooting (``musclesim.ocp.multiple_shooting``) of the paper's parameterisation (21
   nodal excitations per muscle, free t_f, F_v(t_f) = 0, the exact model, 4200 Rosenbrock-W
   steps) in 12 segments, seeded from the best collocation optimum.
3. Both audited (the interval-wise check in place of the whole-motion Radau re-simulation,
   which an open-loop-unstable motion fails whatever its accuracy); the best audited one is
   written to ``--out`` like ``examples/cmj.py`` writes its jump, with every start's and each
   transcription's height and lift-off time in ``summary.json`` (``transcriptions``).
"""

from __future__ import annotations

import argparse
import json
import logging
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

import musclesim as ms
from musclesim.audit import audit
from musclesim.errors import guarded
from musclesim.tasks.cmj import collocation as CC
from musclesim.tasks.cmj import report

#: The generic starts, in order: (kind, t_f guess in s, excitation level).
STARTS = (("rest", 1.0, 0.5), ("down-up", 1.2, 0.3), ("rest", 0.8, 0.2), ("down-up", 1.5, 0.5),
          ("rest", 1.4, 0.4))


@dataclass
class Written:
    """What the report writer needs of a jump result (tasks/cmj/report.py)."""

    model: ms.Model
    cmj: object
    solution: object
    trajectory: object
    stages: list = field(default_factory=list)
    starts: list | None = None
    parameterization: str = "linear"
    radau: dict | None = None
    audit: object | None = None


def _record(label: str, transcription: str, sol, cmj, iv: dict, a, wall: float) -> dict:
    return {"label": label, "transcription": transcription,
            "jump_height_m": -float(sol.J) - cmj.standing_com_height,
            "liftoff_time_s": float(sol.tf), "success": bool(sol.success),
            "iterations": int(sol.nit), "wall_time_s": wall, "audit_passed": bool(a.passed),
            "audit_failed": [c.name for c in a.failures],
            "interval_defects": {k: v for k, v in iv.items()
                                 if k not in ("trajectory", "defects")}}


def main(argv: list[str] | None = None) -> int:
    """Exit status as every musclesim command: 2 bad input, 3 a failed audit, 130 Ctrl-C."""
    return guarded("cmj_collocation", lambda: _main(argv))


def _main(argv: list[str] | None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", default="results/cmj_collocation", metavar="DIR")
    parser.add_argument("--starts", type=int, default=1, help=f"generic starts (1-{len(STARTS)})")
    parser.add_argument("--first-start", type=int, default=1,
                        help="the first of the generic starts to run (default 1), e.g. "
                             "--first-start 3 --starts 3 runs starts 3, 4 and 5")
    parser.add_argument("--meshes", default=None,
                        help="collocation mesh intervals in turn, e.g. 50,100 (default: "
                             f"{','.join(map(str, CC.NODAL_MESHES))} with --nodes 21, "
                             f"{','.join(map(str, CC.MESHES))} with --nodes 0)")
    parser.add_argument("--nodes", type=int, default=21,
                        help="nodal excitation values per muscle (the paper's 21; every mesh "
                             "interval count must be a multiple of nodes - 1), or 0: a value "
                             "at every mesh point")
    parser.add_argument("--single-shooting", metavar="DIR", default=None,
                        help="a results folder of examples/cmj.py: its jump joins the "
                             "comparison (summary.json 'transcriptions')")
    parser.add_argument("--segments", type=int, default=12, help="multiple-shooting segments")
    parser.add_argument("--no-confirm", action="store_true", help="skip the multiple shooting")
    parser.add_argument("--quiet", action="store_true",
                        help="no IPOPT / SLSQP progress lines (every 25th / 10th iteration)")
    args = parser.parse_args(argv)
    nodes = args.nodes or None
    if nodes is not None and nodes < 2:
        print(f"cmj_collocation: --nodes must be 0 or >= 2, got {args.nodes}", file=sys.stderr)
        return 2
    if args.meshes is None:
        args.meshes = ",".join(map(str, CC.NODAL_MESHES if nodes else CC.MESHES))
    try:
        meshes = tuple(int(v) for v in args.meshes.split(","))
        if not meshes or min(meshes) < 2:
            raise ValueError
    except ValueError:
        print(f"cmj_collocation: --meshes must be integers >= 2 separated by commas, got "
              f"'{args.meshes}'", file=sys.stderr)
        return 2
    if not 1 <= args.starts <= len(STARTS):
        print(f"cmj_collocation: --starts must be 1..{len(STARTS)}, got {args.starts}",
              file=sys.stderr)
        return 2
    if not 1 <= args.first_start <= len(STARTS) + 1 - args.starts:
        print(f"cmj_collocation: --first-start must be 1..{len(STARTS) + 1 - args.starts} "
              f"with --starts {args.starts} ({len(STARTS)} starts in all), got "
              f"{args.first_start}", file=sys.stderr)
        return 2
    if nodes is not None and any(N % (nodes - 1) for N in meshes):
        print(f"cmj_collocation: every mesh ({args.meshes}) must be a multiple of nodes - 1 = "
              f"{nodes - 1} (each node a mesh point)", file=sys.stderr)
        return 2
    single = None
    if args.single_shooting is not None:
        try:
            single = json.loads((Path(args.single_shooting) / "summary.json").read_text())
        except (OSError, ValueError) as exc:
            print(f"cmj_collocation: --single-shooting {args.single_shooting}: cannot read its "
                  f"summary.json ({exc}); run examples/cmj.py --out {args.single_shooting} "
                  f"first", file=sys.stderr)
            return 2
    if args.segments < 1:
        print(f"cmj_collocation: --segments must be >= 1, got {args.segments}", file=sys.stderr)
        return 2
    if not args.quiet:  # the multiple-shooting progress lines (musclesim.ocp log, INFO)
        logging.basicConfig(level=logging.INFO, format="%(message)s")
    model = ms.load_model()
    records, results = [], []
    for kind, tf, level in STARTS[args.first_start - 1: args.first_start - 1 + args.starts]:
        label = f"{kind}, t_f {tf} s, u {level}"
        t0 = time.perf_counter()
        print(f"collocation from a generic guess ({label}), meshes {meshes} ...", flush=True)
        res = CC.solve_collocation(model, CC.generic_guess(model, kind, tf=tf, level=level),
                                   meshes=meshes, label=label, verbose=not args.quiet,
                                   control_nodes=nodes)
        a = audit(model, res.solution.trajectory, intervals=res.intervals)
        rec = _record(label, f"radau N={meshes[-1]}" + (f", {nodes} nodes" if nodes else ""),
                      res.solution, res.cmj, res.intervals, a, time.perf_counter() - t0)
        rec["stages"] = res.stages
        records.append(rec)
        results.append((res.solution, res.cmj, res.intervals, a, rec))
        print(f"  {100 * rec['jump_height_m']:.1f} cm, lift-off {rec['liftoff_time_s']:.3f} s, "
              f"audit {'passed' if a.passed else 'FAILED ' + ', '.join(rec['audit_failed'])}"
              f" ({rec['wall_time_s']:.0f} s)", flush=True)
    ok = [r for r in results if r[3].passed] or results
    best_col = max(ok, key=lambda r: r[4]["jump_height_m"])
    col_result = CC.CollocationResult(cmj=best_col[1], solution=best_col[0],
                                      intervals=best_col[2])
    if not args.no_confirm:
        print(f"multiple shooting ({args.segments} segments, 21 nodes, exact model) seeded "
              f"from the best collocation optimum ...", flush=True)
        t0 = time.perf_counter()
        sol, iv, cmj = CC.confirm_by_multiple_shooting(model, col_result,
                                                       segments=args.segments,
                                                       verbose=not args.quiet)
        a = audit(model, sol.trajectory, intervals=iv)
        rec = _record("seeded from the best collocation optimum",
                      f"multiple shooting K={args.segments}", sol, cmj, iv, a,
                      time.perf_counter() - t0)
        records.append(rec)
        results.append((sol, cmj, iv, a, rec))
        print(f"  {100 * rec['jump_height_m']:.1f} cm, lift-off {rec['liftoff_time_s']:.3f} s, "
              f"audit {'passed' if a.passed else 'FAILED ' + ', '.join(rec['audit_failed'])}"
              f" ({rec['wall_time_s']:.0f} s)", flush=True)
    ok = [r for r in results if r[3].passed] or results
    sol, cmj, iv, a, rec = max(ok, key=lambda r: r[4]["jump_height_m"])
    heights = {r[4]["transcription"]: r[4]["jump_height_m"] for r in results}
    out = Path(args.out)
    written = Written(model=model, cmj=cmj, solution=sol, trajectory=sol.trajectory,
                      stages=rec.get("stages", []), radau={"interval_defects": rec[
                          "interval_defects"]}, audit=a)
    paths = report.write_cmj_outputs(out, written)
    summary = json.loads(paths["summary_json"].read_text(encoding="utf-8"))
    summary["transcriptions"] = {
        "runs": records, "shipped": rec["transcription"],
        "height_spread_collocation_starts_m": (
            max(r["jump_height_m"] for r in records if r["transcription"].startswith("radau"))
            - min(r["jump_height_m"] for r in records if r["transcription"].startswith("radau"))),
        "height_difference_between_transcriptions_m": (max(heights.values())
                                                       - min(heights.values())),
        "note": (f"the collocation has {nodes} nodal values per muscle, the multiple shooting "
                 f"the paper's 21: the same parameterisation" if nodes == 21 else
                 "the collocation has a control value at every mesh point, the multiple "
                 "shooting the paper's 21 nodes: their difference includes the control "
                 "resolution (README: with 21 nodes both ways the jump agrees within 0.3 cm)"),
    }
    if single is not None:
        summary["transcriptions"]["single_shooting"] = {
            "folder": str(args.single_shooting),
            "jump_height_m": single["jump_height_m"],
            "liftoff_time_s": single["liftoff_time_s"],
            "countermovement_depth_m": single["countermovement_depth_m"],
            "audit_passed": bool(single["audit"]["passed"]),
            "below_shipped_m": rec["jump_height_m"] - single["jump_height_m"],
            "why_lower": ("single shooting integrates the whole motion from standing: the slow, "
                          "deep countermovement balances on the toe hinge for ~0.7 s, which is "
                          "unstable open-loop, so the optimiser stays with a quick, shallow jump "
                          "(README: 'The jump's real optimum')")}
    summary["audit"] = a.to_dict()
    paths["summary_json"].write_text(json.dumps(summary, indent=2, default=float) + "\n",
                                     encoding="utf-8")
    (out / "audit.txt").write_text(a.table() + "\n", encoding="utf-8")
    print(a.table())
    for r in records:
        status = "pass" if r["audit_passed"] else "FAIL"
        print(f"{r['transcription']:24s} {r['label']:40s} {100 * r['jump_height_m']:6.2f} cm "
              f"lift-off {r['liftoff_time_s']:.3f} s  audit {status}")
    if single is not None:
        ss = summary["transcriptions"]["single_shooting"]
        print(f"{'single shooting':24s} {'examples/cmj.py: ' + str(args.single_shooting):40s} "
              f"{100 * ss['jump_height_m']:6.2f} cm lift-off {ss['liftoff_time_s']:.3f} s  audit "
              f"{'pass' if ss['audit_passed'] else 'FAIL'} (the quick local optimum)")
    print(f"shipped: {rec['transcription']}, {100 * rec['jump_height_m']:.2f} cm")
    print(f"written to {out}/ (summary.json, audit.txt, figures, replay.html)")
    return 0 if a.passed else 3


if __name__ == "__main__":
    raise SystemExit(main())
