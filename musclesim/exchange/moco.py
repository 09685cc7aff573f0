"""A musclesim trajectory as a states-and-controls file ``opensim.MocoTrajectory`` reads.

:func:`write_moco_trajectory` writes an OpenSim table (``.sto``, version 3, tab-separated,
``time`` first) with the header keys ``MocoTrajectory(path)`` reads its column groups by:
``num_states``, ``num_controls`` and zero ``num_multipliers``, ``num_derivatives``,
``num_input_controls``, ``num_slacks``, ``num_parameters`` (the columns are those groups in
that order), ``inDegrees=no``. The columns are named as the model
:func:`~.osim_export.export_osim` writes from the same musclesim model names its states and
controls (checked with opensim in ``tests/test_moco_trajectory.py``):

* states, in musclesim's order, under their OpenSim 4 paths (:func:`.osim_files.state_labels`):
  ``/jointset/<joint>/<joint>/value`` (rad) and ``/speed`` (rad/s),
  ``/forceset/<muscle>/activation`` and ``/forceset/<muscle>/normalized_tendon_force``
  (musclesim's per-leg F_T / F0: the exported muscle has max_isometric_force = legs x F0);
* controls: ``/forceset/<muscle>``, the muscle's excitation (a DeGrooteFregly2016Muscle's
  control).

Samples closer than 1e-6 s to their neighbour are dropped, the event samples kept
(:func:`musclesim.results.io.distinct_times`). Like every module of this package it does not
import ``opensim``.
"""

from __future__ import annotations

import logging
from pathlib import Path

import numpy as np

from ..errors import UsageError
from ..results.io import distinct_times
from ..trajectory import Trajectory
from .osim_files import state_columns, state_labels

log = logging.getLogger("musclesim.exchange.moco")

#: the column groups of a MocoTrajectory file, in column order (keys ``num_<group>``)
MOCO_GROUPS = ("states", "controls", "input_controls", "multipliers", "derivatives", "slacks",
               "parameters")


def control_labels(model) -> dict[str, str]:
    """musclesim control name -> OpenSim 4 control path of the exported model:
    ``excitation/<m>`` -> ``/forceset/<m>``."""
    return {f"excitation/{m}": f"/forceset/{m}" for m in model.muscle_names}


def _fmt(v: float) -> str:
    return repr(float(v))


def write_moco_trajectory(model, traj: Trajectory, path: str | Path, *,
                          name: str | None = None) -> Path:
    """Write the states and controls of ``traj`` as a file ``opensim.MocoTrajectory(path)``
    loads, for the model :func:`~.osim_export.export_osim` writes from ``model`` (module doc).
    Returns the path.

    Raises :class:`~musclesim.errors.UsageError` if ``traj`` lacks a state or control of
    ``model`` (named), has no sample, or ``path`` is a folder or cannot be written.
    """
    path = Path(path)
    if path.is_dir():
        raise UsageError(f"{path}: is a folder; give the .sto file to write, e.g. "
                         f"{path / 'moco_trajectory.sto'}")
    missing = [n for n in (*model.state_names, *model.control_names)
               if n not in traj.state_names and n not in traj.control_names]
    if missing:
        raise UsageError(f"the trajectory lacks {len(missing)} signal(s) of model "
                         f"'{model.description.name}': " + ", ".join(missing[:6])
                         + (" ..." if len(missing) > 6 else ""))
    if len(traj.t) == 0:
        raise UsageError("the trajectory has no samples: nothing to write")
    keep = distinct_times(traj.t, traj.events)
    states, controls = state_labels(model), control_labels(model)
    cols = state_columns(model, traj, keep)
    cols += [np.asarray(traj[c], float)[keep] for c in model.control_names]
    table = np.column_stack(cols)
    counts = {"states": len(model.state_names), "controls": len(model.control_names)}
    header = [name or path.stem, "inDegrees=no"]
    header += [f"num_{g}={counts.get(g, 0)}" for g in MOCO_GROUPS]
    header += ["DataType=double", "version=3", "endheader"]
    labels = ["time", *(states[s] for s in model.state_names),
              *(controls[c] for c in model.control_names)]
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        with path.open("w", newline="") as f:
            f.write("\n".join(header) + "\n")
            f.write("\t".join(labels) + "\n")
            for row in table:
                f.write("\t".join(_fmt(v) for v in row) + "\n")
    except OSError as exc:
        raise UsageError(f"{path}: cannot write the file ({exc.strerror or exc}); give a path "
                         "you can write to") from None
    log.info("wrote %s (%d times, %d states, %d controls)", path, table.shape[0],
             counts["states"], counts["controls"])
    return path
