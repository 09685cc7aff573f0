"""Rising from a chair, the paper's second task, with three criteria side by side.

    python examples/sit_to_stand.py [--criteria energy,force-rate,effort]
                                    [--out results/sit_to_stand] [--meshes 20,40,80]

The problem is ``musclesim.tasks.sit_to_stand``: from the static seated state (the shipped
model's seat, with GMAX wrapped at the hip, assets/README.md §11 and §13) to quiet standing in
2 s. Each criterion is solved by Radau collocation on refined meshes, checked interval by
interval with the exact model and audited. Per criterion, ``<out>/<criterion>/`` receives
trajectories.csv, summary.json (the audit, the interval check, the measures),
fig_signals.png (angles, ground and seat forces, excitations, COM), fig_stick_figures.png
and replay.html. Exit status 3 if an audit fails.
"""

from __future__ import annotations

import argparse
import sys

from musclesim.errors import guarded
from musclesim.tasks.sit_to_stand.command import add_arguments, run


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="sit_to_stand", description=__doc__.split("\n")[0])
    add_arguments(p)
    return guarded("sit_to_stand", lambda: run(p.parse_args(argv)))


if __name__ == "__main__":
    sys.exit(main())
