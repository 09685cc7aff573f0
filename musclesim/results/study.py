"""A task solved, checked and written, whatever the task: what every task's runner would
otherwise copy.

* :func:`solve_checked`: direct collocation (:class:`musclesim.ocp.collocation.DirectCollocation`)
  on refined meshes from a guess (:func:`musclesim.ocp.collocation.solve_meshes`), the finest
  converged solution kept, the exact model's interval check
  (:func:`musclesim.integrate.reference.verify_collocation`), the audit
  (:func:`musclesim.audit.audit`) and the movement's measures (its peaks,
  :func:`musclesim.results.analysis.movement_peaks`, and with a seat the audit's seat-off
  time), in one :class:`Checked`;
* :func:`measures_table`: the measures of several solutions side by side, as text;
* :func:`write_outputs`: the results folder a person opens — ``trajectories.csv`` (states,
  controls), ``summary.json`` (objective, solver, stages, audit, interval check, measures, the
  model's variant — seat on, wrap surfaces — and its files with their hashes),
  ``fig_signals.png``, ``fig_stick_figures.png`` and ``replay.html``;
* :func:`recorded_model`: the model a results folder was written with (its seat and wraps
  switched on again), for ``musclesim replay``.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from ..audit import Audit, audit
from ..integrate.reference import verify_collocation
from ..ocp.collocation import DirectCollocation, solve_meshes
from ..ocp.problem import Problem
from ..ocp.solution import Solution
from ..trajectory import Trajectory
from .analysis import model_files, movement_peaks, solver_info
from .io import TRAJECTORY_FILES, to_jsonable, write_json, write_trajectory


@dataclass(frozen=True)
class Posed:
    """A task posed: the model it runs on, its problem, a guess, and how it ends ("stance":
    on the ground to the last sample; "liftoff": the last sample leaves the ground)."""

    model: Any
    problem: Problem
    guess: Trajectory | Solution
    ends: str = "stance"


@dataclass(frozen=True)
class Checked:
    """A solution with what was checked: every mesh's solution (coarsest first), the interval
    check, the audit and the measures (:func:`movement_peaks`; ``seat_off_s`` with a seat)."""

    solution: Solution
    stages: tuple[Solution, ...]
    intervals: dict
    audit: Audit
    measures: dict[str, float]

    @property
    def passed(self) -> bool:
        """Converged and audited."""
        return bool(self.solution.success and self.audit.passed)


def solve_checked(posed: Posed, meshes: tuple[int, ...], *, verbose: bool = False,
                  **options: Any) -> Checked:
    """Solve ``posed.problem`` by Radau collocation on ``meshes`` (interval counts, each
    warm-started from the last; stops at the first that fails) from ``posed.guess``, on the
    model's state boxes with the path rows at every collocation point; ``options`` go to
    :class:`DirectCollocation` (tol 1e-6 and max_iter 1500 unless given). The finest
    converged solution (the last stage's if none converged) is checked on the exact model and
    audited as a motion that ends as ``posed.ends`` says (:func:`musclesim.audit.audit`)."""
    model = posed.model
    settings = {"tol": 1e-6, "max_iter": 1500, "path_points": "collocation", **options}
    method = DirectCollocation(intervals=meshes[0], state_bounds=model.state_bounds(),
                               verbose=verbose, **settings)
    stages = tuple(solve_meshes(posed.problem, method, posed.guess, meshes))
    sol = next((s for s in reversed(stages) if s.success), stages[-1])
    iv = verify_collocation(model, sol)
    aud = audit(model, sol.trajectory, intervals=iv, ends=posed.ends)
    measures = movement_peaks(model, sol.trajectory)
    if model.seat is not None:
        off = aud["seat_off"].value
        measures["seat_off_s"] = float("nan") if off is None else float(off)
    return Checked(sol, stages, iv, aud, measures)


def write_outputs(out: str | Path, model, checked: Checked, *, task: str, title: str,
                  extra: dict[str, Any] | None = None) -> dict[str, Path]:
    """Write the results folder of :data:`checked` (module docstring) in ``out``: ``task``
    names the task in the summary, ``title`` heads the figures and the replay; ``extra`` adds
    entries to the summary. Returns the paths by role (trajectory, summary, signals, stick,
    replay)."""
    from .figures import fig_signals
    from .replay import write_html
    from .stick import fig_stick_figures

    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    sol, traj = checked.solution, checked.solution.trajectory
    summary = {"task": task, "title": title, "objective_J": float(sol.J), **(extra or {}),
               "measures": checked.measures, "audit": checked.audit.to_dict(),
               "intervals": checked.intervals, "solver": solver_info(sol),
               "stages": [{"intervals": s.info.get("intervals"), "success": bool(s.success),
                           "message": s.message, "J": float(s.J), "iterations": int(s.nit),
                           "wall_time_s": float(s.wall_time)} for s in checked.stages],
               "model": {"seat": model.seat is not None,
                         "wrap_surfaces": len(model.description.wraps)},
               "model_files": model_files(model)}
    return {"trajectory": write_trajectory(traj, out / TRAJECTORY_FILES[0]),
            "summary": write_json(to_jsonable(summary), out / "summary.json"),
            "signals": fig_signals(model, traj, out / "fig_signals.png", title=title),
            "stick": fig_stick_figures(model, traj, out / "fig_stick_figures.png", title=title),
            "replay": write_html(model, traj, out / "replay.html", title=title)}


def measures_table(rows: Sequence[tuple[str, Checked]], columns: Mapping[str, str]) -> str:
    """A plain-text table: one row per (label, checked), whether it passed, then the measures
    named by ``columns`` (measure key → header)."""
    lines = [f"{'':12s} {'passed':6s}" + "".join(f"{h:>12s}" for h in columns.values())]
    lines += [f"{label:12s} {str(c.passed):6s}" + "".join(f"{c.measures[k]:12.2f}"
                                                         for k in columns) for label, c in rows]
    return "\n".join(lines)


def recorded_model(model, results: str | Path):
    """``model`` as the results folder (or the folder of the file) ``results`` records it in
    its ``summary.json`` (``model``: the seat switched on, the shipped wrap surfaces applied);
    ``model`` itself when the folder records nothing."""
    import json

    folder = Path(results) if Path(results).is_dir() else Path(results).parent
    try:
        variant = json.loads((folder / "summary.json").read_text()).get("model", {})
    except (OSError, ValueError, AttributeError):
        return model
    if not isinstance(variant, dict):
        return model
    if variant.get("seat") and model.seat is None:
        model = model.with_seat()
    if variant.get("wrap_surfaces") and not model.description.wraps:
        model = model.with_wraps()
    return model
