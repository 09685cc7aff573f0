"""Write everything a countermovement-jump solution leaves behind, in one folder.

:func:`write_cmj_outputs` takes a :class:`~musclesim.tasks.cmj.CMJResult` (or any object with
its fields: ``model``, ``cmj``, ``solution``, ``trajectory``, ``starts``, ``stages``) and writes

* ``summary.json``      :func:`musclesim.tasks.cmj.summary.jump_summary` plus the solver's outcome,
  the multi-start spread and the file list (strict JSON);
* ``trajectories.csv``  states, excitations and the derived signals (GRF, COM, joint angles in
  degrees, percent of contact) in SI (angles: the ``*_deg`` columns);
* ``trajectories.sto``  the same as an OpenSim Storage file (``q/*`` in degrees, see
  :mod:`musclesim.results.io`);
* ``jumper.osim``, ``jump_coordinates.mot``, ``jump_states.sto``  the model as an OpenSim 4
  model, the jump's coordinates as an OpenSim motion (degrees; load it onto the model in the
  OpenSim GUI) and every state under its OpenSim state path (:mod:`musclesim.exchange`);
* ``moco_trajectory.sto`` states and excitations as ``opensim.MocoTrajectory`` reads them
  (:mod:`musclesim.exchange.moco`: e.g. a Moco guess or a tracking reference);
* ``fig5_joint_angles.png`` … ``fig8_com.png`` (:mod:`musclesim.tasks.cmj.plots`);
* ``replay.html``       the self-contained browser replay (:mod:`musclesim.results.replay`);
* with ``comparison`` (e.g. the bang-bang solution): ``comparison.json`` and
  ``comparison.txt``, the table of both solutions next to the paper's and the subjects' values.
  The comparison's own outputs are not written here (call this function again for it).

The objective is taken as ``objective_J_m = −solution.J``: the problem minimises −J of Eq. 33.
"""

from __future__ import annotations

import logging
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from ...results import io
from ...results.analysis import solver_info
from . import plots
from .summary import PAPER, SUBJECTS, derived_signals, jump_summary

log = logging.getLogger("musclesim.tasks.cmj.report")

LABELS = {"nodal": "parameter optimisation, Eq. 32", "bang_bang": "bang-bang, Eq. 31"}


def _objective(solution) -> float | None:
    J = getattr(solution, "J", None)
    return None if J is None or not np.isfinite(J) else -float(J)


def multistart_summary(starts: Sequence[Mapping[str, Any]] | None) -> dict[str, Any] | None:
    """The spread of the objective over the starts of a multi-start solve.

    Each start is a dict with ``J_m`` (the objective of Eq. 33, m, larger is better) or ``J``
    (the minimised cost, −J of Eq. 33); ``feasible`` is kept when present.
    """
    if not starts:
        return None

    def objective(s: Mapping[str, Any]) -> float | None:
        v = s.get("J_m", None if s.get("J") is None else -float(s["J"]))
        return None if v is None or not np.isfinite(v) else float(v)

    values = [v for v in (objective(s) for s in starts) if v is not None]
    out: dict[str, Any] = {"n_starts": len(starts), "starts": list(starts)}
    if values:
        out.update({"objective_J_m": values, "best_J_m": max(values), "worst_J_m": min(values),
                    "median_J_m": float(np.median(values)),
                    "spread_J_m": max(values) - min(values)})
        feasible = [objective(s) for s in starts if s.get("feasible", True)]
        feasible = [v for v in feasible if v is not None]
        if feasible and len(feasible) < len(values):
            out["spread_J_m_feasible_only"] = max(feasible) - min(feasible)
    return out


def _jsonable_or_text(obj: Any) -> Any:
    try:
        return io.to_jsonable(obj)
    except TypeError:
        return repr(obj)


def summarize_result(result, *, kind: str = "nodal") -> dict[str, Any]:
    """:func:`jump_summary` of a result, with solver, multi-start spread and stages."""
    solution = getattr(result, "solution", None)
    cmj = getattr(result, "cmj", None)
    summary = jump_summary(
        result.model, result.trajectory,
        solver=None if solution is None else solver_info(solution),
        objective_J_m=None if solution is None else _objective(solution),
        standing_com_height=None if cmj is None else cmj.standing_com_height, kind=kind)
    summary["multistart"] = multistart_summary(getattr(result, "starts", None))
    stages = getattr(result, "stages", None)
    if stages is not None:
        summary["stages"] = _jsonable_or_text(stages)
    return summary


# --- the table ---------------------------------------------------------------------------------
def _fmt(v, spec: str) -> str:
    return "-" if v is None else format(v, spec)


def _get(summary: Mapping[str, Any], key: str) -> Any:
    """``summary[key]``, where ``a/b`` means ``summary[a][b]``; None if absent."""
    v: Any = summary
    for part in key.split("/"):
        if not isinstance(v, Mapping) or part not in v:
            return None
        v = v[part]
    return v


ROWS = (  # label, summary key, scale, format, paper key, subjects' value
    ("jump height (cm)", "jump_height_m", 100.0, ".1f", "jump_height_m", "49-60"),
    ("lift-off time (s)", "liftoff_time_s", 1.0, ".3f", "liftoff_time_s", "1.1-1.3"),
    ("peak vertical GRF (BW)", "peak_vertical_grf_bw", 1.0, ".2f", "peak_vertical_grf_bw",
     "1.8-3.2"),
    ("  same, 10 ms mean (BW)", "ground_reaction/peak_vertical_bw_10ms_mean", 1.0, ".2f", None,
     "-"),
    ("peak COM vertical acc. (m/s^2)", "peak_com_vertical_acceleration_ms2", 1.0, ".1f",
     "peak_com_vertical_acceleration_ms2", "14 (mean)"),
    ("peak fore-aft GRF (BW)", "peak_fore_aft_grf_bw", 1.0, ".2f", None, "< 0.5"),
    ("countermovement depth (cm)", "countermovement_depth_m", 100.0, ".1f", None, "-"),
    ("objective J, Eq. 33 (m)", "objective_J_m", 1.0, ".4f", None, "-"),
    ("multi-start spread of J (cm)", "multistart/spread_J_m", 100.0, ".2f", None, "-"),
)


def comparison_table(columns: Sequence[tuple[str, Mapping[str, Any]]]) -> str:
    """A plain-text table: one column per (label, summary), then the paper's and subjects'."""
    paper_cols = [("paper Eq. 32", PAPER["parameter_optimization_eq32"]),
                  ("paper Eq. 31", PAPER["bang_bang_eq31"])]
    head = ["quantity", *(c[0] for c in columns), *(p[0] for p in paper_cols), "subjects"]
    body = []
    for label, key, scale, spec, pkey, subj in ROWS:
        row = [label]
        for _, s in columns:
            v = _get(s, key)
            row.append(_fmt(None if v is None else v * scale, spec))
        for _, p in paper_cols:
            if pkey is not None:
                row.append(_fmt(p[pkey] * scale, spec))
            else:
                row.append("< 0.5" if key == "peak_fore_aft_grf_bw" else "-")
        row.append(subj)
        body.append(row)
    for label, key, spec in (("solver status", "status", "s"), ("iterations", "iterations", "d"),
                             ("wall time (s)", "wall_time_s", ".0f"),
                             ("max constraint violation", "max_constraint_violation", ".1e")):
        row = [label]
        for _, s in columns:
            v = (s.get("solver") or {}).get(key)
            if key == "wall_time_s" and (s.get("notes") or {}).get("original_wall_time_s"):
                v = s["notes"]["original_wall_time_s"]  # a replayed solve: the original time
            row.append(_fmt(v, spec))
        body.append(row + ["", "", ""])
    widths = [max(len(r[i]) for r in [head, *body]) for i in range(len(head))]
    lines = ["  ".join(c.ljust(w) if i == 0 else c.rjust(w)
                       for i, (c, w) in enumerate(zip(r, widths, strict=True))).rstrip()
             for r in [head, *body]]
    lines.insert(1, "-" * len(lines[0]))
    return "\n".join(lines)


def comparison_summary(columns: Sequence[tuple[str, str, Mapping[str, Any]]]) -> dict[str, Any]:
    """``comparison.json``: (label, kind, summary) per solution, with the paper and subjects."""
    keys = [r[1] for r in ROWS]
    return {"solutions": [{"label": label, "kind": kind, **{k: _get(s, k) for k in keys},
                           "objective_J_m": s.get("objective_J_m"), "solver": s.get("solver"),
                           "comparison_with_paper": s.get("comparison_with_paper")}
                          for label, kind, s in columns],
            "paper": PAPER, "subjects": SUBJECTS}


# --- writing -----------------------------------------------------------------------------------
def result_kind(result_like) -> str:
    """"bang_bang" for a switching-time (Eq. 31) result, else "nodal" (Eq. 32)."""
    return "bang_bang" if getattr(result_like, "parameterization", None) == "switching" \
        else "nodal"


def write_cmj_outputs(out_dir: str | Path, result_like, *, comparison=None,
                      kind: str | None = None, comparison_kind: str | None = None,
                      label: str | None = None,
                      comparison_label: str | None = None, replay_html: bool = True,
                      notes: Mapping[str, Any] | None = None) -> dict[str, Path]:
    """Write the jump's files into ``out_dir`` (see the module doc); return their paths by name.

    ``kind`` names which of the paper's solutions ``result_like`` is compared with ("nodal",
    Eq. 32, or "bang_bang", Eq. 31; default from its ``parameterization``, see
    :func:`result_kind`); ``comparison`` (a second result, of ``comparison_kind``) is drawn in
    the figures in a lighter line and tabulated in ``comparison.json``/``.txt``. ``notes`` are
    stored as ``summary["notes"]`` (how the run was made, e.g. a solution replayed from a
    checkpoint).
    """
    kind = kind or result_kind(result_like)
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    model, traj = result_like.model, result_like.trajectory
    label = label or LABELS.get(kind, kind)
    summary = summarize_result(result_like, kind=kind)
    if notes:
        summary["notes"] = dict(notes)
    paths: dict[str, Path] = {}

    full = traj.with_extra(**derived_signals(model, traj))
    paths["trajectories_csv"] = io.write_csv(full, out / "trajectories.csv")
    paths["trajectories_sto"] = io.write_sto(full, out / "trajectories.sto",
                                             name="musclesim countermovement jump")
    from ...exchange import moco, osim_export, osim_files

    paths["osim_model"] = osim_export.export_osim(model, out / "jumper.osim")
    paths["jump_coordinates_mot"] = osim_files.write_motion(
        model, traj, out / "jump_coordinates.mot", name="musclesim countermovement jump")
    paths["jump_states_sto"] = osim_files.write_states(
        model, traj, out / "jump_states.sto", name="musclesim countermovement jump states")
    paths["moco_trajectory_sto"] = moco.write_moco_trajectory(
        model, traj, out / "moco_trajectory.sto", name="musclesim countermovement jump")

    other = None
    if comparison is not None:
        comparison_kind = comparison_kind or result_kind(comparison)
        comparison_label = comparison_label or LABELS.get(comparison_kind, comparison_kind)
        other = (comparison.trajectory, comparison_label)
    paths.update(plots.write_figures(model, traj, out, label=label, comparison=other))

    if replay_html:
        from ...results import replay

        paths["replay_html"] = replay.write_html(model, traj, out / "replay.html",
                                                 title=f"musclesim countermovement jump: {label}")

    if comparison is not None:
        other_summary = summarize_result(comparison, kind=comparison_kind)
        cols = [(label, kind, summary), (comparison_label, comparison_kind, other_summary)]
        paths["comparison_json"] = io.write_json(comparison_summary(cols),
                                                 out / "comparison.json")
        table = comparison_table([(c[0], c[2]) for c in cols])
        paths["comparison_txt"] = out / "comparison.txt"
        paths["comparison_txt"].write_text(table + "\n", encoding="utf-8")
        log.info("comparison:\n%s", table)

    summary["files"] = {name: p.name for name, p in paths.items()} | {
        "summary_json": "summary.json"}
    paths["summary_json"] = io.write_json(summary, out / "summary.json")
    return paths
