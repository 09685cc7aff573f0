"""``musclesim sit-to-stand`` (and ``examples/sit_to_stand.py``): each criterion solved by
collocation on refined meshes, checked, audited and written; exit 3 if one fails."""

import argparse
from pathlib import Path

from ...arguments import counts_from, names_from
from ...model.model import load_model
from ...results.study import measures_table, solve_checked, write_outputs
from .problem import CRITERIA, build_problem

COLUMNS = {"seat_off_s": "seat-off s", "peak_trunk_lean_deg": "lean deg",
           "peak_knee_extensor_moment_Nm_per_kg": "knee N m/kg",
           "peak_hip_extensor_moment_Nm_per_kg": "hip N m/kg", "peak_vertical_grf_bw": "GRF BW"}


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--criteria", default=",".join(CRITERIA), help=f"of {', '.join(CRITERIA)}")
    p.add_argument("--out", default="results/sit_to_stand", help="one subfolder per criterion")
    p.add_argument("--meshes", default="20,40,80", help="collocation intervals, coarse to fine")
    p.add_argument("--model", default=None, help="model file (default: the shipped jumper)")


def run(args: argparse.Namespace) -> int:
    names = names_from("--criteria", args.criteria, CRITERIA)
    meshes, model, rows = counts_from("--meshes", args.meshes), load_model(args.model), []
    for c in names:
        print(f"sit-to-stand, minimum {c}: Radau on {meshes} intervals ...", flush=True)
        posed = build_problem(model, c)
        done = solve_checked(posed, meshes)
        paths = write_outputs(Path(args.out) / c, posed.model, done, task="sit-to-stand",
                              title=f"sit-to-stand, minimum {c}", extra={"criterion": c})
        print(done.audit.table(), f"\nwrote {paths['summary'].parent}", flush=True)
        rows.append((c, done))
    print(measures_table(rows, COLUMNS), "\n(moments: net muscle moment per leg; GRF: peak "
          "vertical ground force)")
    return 0 if all(d.passed for _, d in rows) else 3
