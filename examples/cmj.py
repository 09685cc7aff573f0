"""The maximum-height countermovement jump of Pandy, Anderson & Hull (1992), end to end.

    python examples/cmj.py                       # 8 muscles x 21 nodes + t_f = 169 variables
    python examples/cmj.py --quick               # coarse check, under a minute
    python examples/cmj.py --bang-bang           # also the Eq. 31 comparator, and a table of both
    python examples/cmj.py --starts 4 --seed 1   # multi-start: the spread of J
    python examples/cmj.py --resume              # continue an interrupted run
    musclesim cmj ...                            # the same from the command line

Writes to ``--out`` (default ``results/cmj``): ``summary.json``, ``trajectories.csv``,
``trajectories.sto`` (OpenSim), ``fig5_joint_angles.png`` … ``fig8_com.png`` (the paper's
Figs. 5–8 against percent of ground contact time), ``replay.html``; with ``--bang-bang`` also
``bang_bang/`` (the same for Eq. 31) and ``comparison.txt``/``.json``.
"""

from __future__ import annotations

import argparse
import sys
import time

import musclesim as ms
from musclesim.tasks.cmj import build_problem
from musclesim.tasks.cmj import run as cmj_run


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    cmj_run.add_arguments(parser)
    args = parser.parse_args(argv)
    try:  # bad options (--nodes 1, an --out that cannot be made, ...) before any work
        cmj_run.check_arguments(args)
    except ms.MusclesimError as exc:
        print(f"cmj: {exc}", file=sys.stderr)
        return 2

    # %% 1. Build: the jumper (--model, default the shipped one), standing still, and the
    # problem of Eqs. 33-35 (joint ranges and friction from the model files as path constraints)
    try:
        model = ms.load_model(args.model)
        cmj = build_problem(model)
    except ms.MusclesimError as exc:
        print(f"cmj: {exc}", file=sys.stderr)
        return 2
    print(f"model {model.description.name}: {len(model.muscle_names)} muscles, body weight "
          f"{model.body_weight:.1f} N, standing COM height {cmj.standing_com_height:.3f} m")
    print(f"problem: {len(model.muscle_names)} x {args.nodes} nodes + t_f = "
          f"{len(model.muscle_names) * args.nodes + 1} variables"
          + (" (--quick: a coarse stage only)" if args.quick else ""))

    # %% 2. Solve (musclesim.tasks.cmj.solve_cmj; with --bang-bang also Eq. 31) -------------
    t0 = time.perf_counter()
    try:
        solved = cmj_run.solve(args, model)
    except ms.MusclesimError as exc:
        print(f"cmj: {exc}", file=sys.stderr)
        return 1
    print(f"solved in {time.perf_counter() - t0:.0f} s wall time")

    # %% 3. Write: summary.json, CSV/.sto, Figs. 5-8, replay.html (+ bang_bang/, comparison) --
    paths = cmj_run.write(args, solved)

    # %% 4. Print the summary table (next to the paper's and the subjects' values) and files -
    print()
    print(cmj_run.table(paths))
    import json

    check = json.loads(paths["summary_json"].read_text())["validation_radau"]
    if "difference_at_tf_m" in check:
        print(f"Radau re-simulation (rtol {check['rtol']:g}) of the optimal excitations: jump "
              f"height {100 * check['jump_height_radau_at_tf_m']:.2f} cm vs "
              f"{100 * check['jump_height_optimizer_m']:.2f} cm "
              f"({1e3 * check['difference_at_tf_m']:+.2f} mm)")
    print()
    for name, path in paths.items():
        print(f"  {name:28s} {path}")

    # %% 5. The physical-validity audit (joint ranges, friction, muscles, guards, Radau) decides
    # the exit status: non-zero, naming the failing checks, unless --allow-invalid
    return cmj_run.audit_status(paths, allow_invalid=args.allow_invalid,
                                echo=lambda m: print(f"cmj: {m}", file=sys.stderr))


if __name__ == "__main__":
    raise SystemExit(main())
