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

import musclesim as ms
from musclesim.errors import guarded
from musclesim.tasks import cmj as C
from musclesim.tasks.cmj import run as cmj_run


def build(model: ms.Model) -> C.CMJ:
    """The problem of Eqs. 33-35 (tasks/cmj/problem.py): from standing still, maximise the COM
    apex at the lift-off event (F_v falls through 0), 0 <= u <= 1, the joint ranges and foot
    friction of the model files as path constraints."""
    return C.build_problem(model)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    cmj_run.add_arguments(parser)
    args = parser.parse_args(argv)
    # a bad input (--nodes 1, an --out holding an unfinished run, a broken model) exits 2 with
    # one line, a failed solve 1, a failed audit 3, Ctrl-C 130 (checkpoints kept for --resume)
    return guarded("cmj", lambda: run(args),
                   resumable=lambda: cmj_run.has_checkpoints(args.out))


def run(args: argparse.Namespace) -> int:
    cmj_run.check_arguments(args)  # before any work, before anything is written
    model = ms.load_model(args.model)
    jump = build(model)
    cmj_run.prepare_out(args)
    print(f"model {model.description.name}: {model.nu} muscles, body weight "
          f"{model.body_weight:.1f} N, standing COM height {jump.standing_com_height:.3f} m; "
          f"{model.nu} x {args.nodes} nodes + T = {model.nu * args.nodes + 1} variables")

    # Solve: solve(problem, method) in stages (tasks/cmj/strategy.py), then the Eq. 31
    # bang-bang comparator from the nodal solution if asked; checkpoints in --out
    solved = cmj_run.solve(model, out=args.out, nodes=args.nodes, quick=args.quick,
                           starts=args.starts, seed=args.seed, workers=args.workers,
                           gradient=args.gradient, bang_bang=args.bang_bang,
                           resume=args.resume)
    sol = solved.nodal.solution
    print(f"solved in {solved.wall_times_s['nodal']:.0f} s: jump "
          f"{100 * (-sol.J - jump.standing_com_height):.1f} cm, lift-off {sol.tf:.3f} s")

    # Write summary.json, CSV/.sto/.mot, Figs. 5-8, stick figures, replay.html, audit.txt;
    # the physical-validity audit (ranges, friction, muscles, guards, Radau) sets the status
    paths = cmj_run.write(args.out, solved, allow_invalid=args.allow_invalid)
    print(cmj_run.table(paths))
    for name, path in paths.items():
        print(f"  {name:28s} {path}")
    return cmj_run.audit_status(paths, allow_invalid=args.allow_invalid,
                                echo=lambda m: print(f"cmj: {m}", file=sys.stderr))


if __name__ == "__main__":
    raise SystemExit(main())
