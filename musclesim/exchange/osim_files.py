"""A musclesim trajectory as OpenSim files: a motion (``.mot``) and a states table (``.sto``).

Both are OpenSim Storage text files (version 1: a header ending in ``endheader``, then
tab-separated columns, ``time`` first) for the model :func:`~.osim_export.export_osim` writes
from the same musclesim model (coordinate names = musclesim joint names, coordinate values =
musclesim's q).

* :func:`write_motion`: the joint coordinates in degrees (``inDegrees=yes``), one column per
  coordinate named as the coordinate: the file the OpenSim GUI loads onto the model
  (File > Load Motion) to play the jump.
* :func:`write_states`: every state variable of the exported model under its OpenSim 4 path
  (``/jointset/<joint>/<coordinate>/value`` and ``/speed``, ``/forceset/<muscle>/activation``
  and ``/forceset/<muscle>/normalized_tendon_force``), SI units and radians
  (``inDegrees=no``), as ``opensim.StatesTrajectory.createFromStatesTable(model, table)``
  expects. ``normalized_tendon_force`` = musclesim's per-leg F_T / F0 (the exported muscle has
  max_isometric_force = legs x F0, so the two agree).

Samples closer than 1e-6 s to their neighbour (a lift-off sample appended just after a grid
point) are dropped, the event sample kept: the one rule of
:func:`musclesim.results.io.distinct_times`.
"""

from __future__ import annotations

import logging
from pathlib import Path

import numpy as np

from ..results.io import distinct_times
from ..trajectory import Trajectory

log = logging.getLogger("musclesim.exchange.osim_files")


def _fmt(v: float) -> str:
    return repr(float(v))


def state_labels(model) -> dict[str, str]:
    """musclesim state name -> OpenSim 4 state path of the exported model.

    ``q/<j>`` -> ``/jointset/<j>/<j>/value``, ``qdot/<j>`` -> ``.../speed``,
    ``activation/<m>`` -> ``/forceset/<m>/activation``, ``tendon_force/<m>`` ->
    ``/forceset/<m>/normalized_tendon_force`` (divide by F0 per leg).
    """
    out = {}
    for j in model.joint_names:
        out[f"q/{j}"] = f"/jointset/{j}/{j}/value"
        out[f"qdot/{j}"] = f"/jointset/{j}/{j}/speed"
    for m in model.muscle_names:
        out[f"activation/{m}"] = f"/forceset/{m}/activation"
        out[f"tendon_force/{m}"] = f"/forceset/{m}/normalized_tendon_force"
    return out


def _write(path: Path, name: str, labels: list[str], table: np.ndarray, in_degrees: bool
           ) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    header = [name, "version=1", f"nRows={table.shape[0]}", f"nColumns={table.shape[1]}",
              f"inDegrees={'yes' if in_degrees else 'no'}", "endheader"]
    with path.open("w", newline="") as f:
        f.write("\n".join(header) + "\n")
        f.write("\t".join(labels) + "\n")
        for row in table:
            f.write("\t".join(_fmt(v) for v in row) + "\n")
    log.info("wrote %s (%d rows, %d columns)", path, table.shape[0], table.shape[1])
    return path


def state_columns(model, traj: Trajectory, keep: np.ndarray) -> list[np.ndarray]:
    """The time and every state at the samples ``keep``, in OpenSim's units (tendon forces
    normalised by F0, as DeGrooteFregly2016Muscle's state; the rest as musclesim has them), in
    ``model.state_names`` order after the time."""
    F0 = dict(zip(model.muscle_names, model.muscles.F0, strict=True))
    cols = [np.asarray(traj.t, float)[keep]]
    for ours in model.state_names:
        v = np.asarray(traj[ours], float)[keep]
        if ours.startswith("tendon_force/"):
            v = v / F0[ours.split("/", 1)[1]]
        cols.append(v)
    return cols


def write_motion(model, traj: Trajectory, path: str | Path, *, name: str | None = None
                 ) -> Path:
    """Write the joint coordinates of ``traj`` as an OpenSim motion file (degrees).

    Columns: ``time`` and one per coordinate of the exported model (``mtp``, ``ankle``,
    ``knee``, ``hip``), ``inDegrees=yes``. Returns the path.
    """
    keep = distinct_times(traj.t, traj.events)
    cols = [np.asarray(traj.t, float)[keep]]
    cols += [np.degrees(np.asarray(traj[f"q/{j}"], float)[keep]) for j in model.joint_names]
    return _write(Path(path), name or Path(path).stem, ["time", *model.joint_names],
                  np.column_stack(cols), True)


def write_states(model, traj: Trajectory, path: str | Path, *, name: str | None = None
                 ) -> Path:
    """Write every state of ``traj`` under its OpenSim 4 state path (radians, SI).

    Loads with ``opensim.StatesTrajectory.createFromStatesTable(osim_model,
    opensim.TimeSeriesTable(path))`` on the model :func:`~.osim_export.export_osim` writes from
    ``model``. Returns the path.
    """
    keep = distinct_times(traj.t, traj.events)
    labels = state_labels(model)
    cols = state_columns(model, traj, keep)
    return _write(Path(path), name or Path(path).stem,
                  ["time", *(labels[s] for s in model.state_names)], np.column_stack(cols),
                  False)
