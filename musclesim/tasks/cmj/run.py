"""Solve the countermovement jump and write its results: the steps behind ``musclesim cmj``.

``examples/cmj.py`` walks through the same steps one section at a time; the command line runs
:func:`run`. Options (:func:`add_arguments`): ``--out DIR`` (default ``results/cmj``),
``--nodes``, ``--quick``, ``--resume``, ``--bang-bang``, ``--starts N``, ``--seed``,
``--workers``.

With ``--bang-bang`` the Eq. 31 comparator is solved from the nodal solution
(:func:`musclesim.tasks.cmj.solve_bang_bang_event`). The nodal outputs go to DIR, the
bang-bang ones to DIR/bang_bang, and the table of both to DIR/comparison.txt (and .json).
"""

from __future__ import annotations

import argparse
import logging
import multiprocessing
import os
import time
from concurrent.futures import Executor, ProcessPoolExecutor
from dataclasses import dataclass, field
from pathlib import Path

from ...errors import UsageError
from . import report as cmj_report

log = logging.getLogger("musclesim.tasks.cmj.run")


def add_arguments(p: argparse.ArgumentParser) -> None:
    """The jump's command-line options (shared by ``musclesim cmj`` and ``examples/cmj.py``)."""
    p.add_argument("--model", default=None, metavar="TOML",
                   help="model file (default: the shipped jumper, assets/jumper.toml)")
    p.add_argument("--out", default="results/cmj", metavar="DIR",
                   help="output folder (default results/cmj)")
    p.add_argument("--nodes", type=int, default=21,
                   help="control nodes per muscle (default 21: 8 x 21 + 1 = 169 variables)")
    p.add_argument("--quick", action="store_true",
                   help="one coarse stage (few nodes, short integration): a check in < 1 min")
    p.add_argument("--resume", action="store_true",
                   help="continue an interrupted run from the checkpoints in DIR/checkpoints")
    p.add_argument("--fresh", action="store_true",
                   help="discard the checkpoints of an unfinished run in DIR and start afresh "
                        "(without --resume or --fresh such a folder is refused)")
    p.add_argument("--bang-bang", action="store_true",
                   help="also solve the bang-bang comparator (Eq. 31, switching times) and "
                        "tabulate both")
    p.add_argument("--starts", type=int, default=1,
                   help="solve from N initial guesses and report the spread of J (default 1)")
    p.add_argument("--seed", type=int, default=0, help="seed of the perturbed initial guesses")
    p.add_argument("--gradient", choices=("exact", "fd"), default="exact",
                   help="exact (reverse sweep, default) or fd (the paper's forward differences, "
                        "batched on SIMD lanes)")
    p.add_argument("--workers", type=int, default=None,
                   help="processes for the multi-start (default: min(starts, CPUs); 1 = serial)")
    p.add_argument("--allow-invalid", action="store_true",
                   help="keep a result that fails its physical-validity audit (exit status 0; "
                        "summary.json marks it); without it such a run exits with status 3")


@dataclass
class Solved:
    """The nodal result and, with ``--bang-bang``, the bang-bang one, with their wall times."""

    nodal: object
    bang_bang: object | None = None
    wall_times_s: dict[str, float] = field(default_factory=dict)


def _executor(starts: int, workers: int | None) -> Executor | None:
    if starts <= 1:
        return None
    workers = workers or min(starts, os.cpu_count() or 1)
    if workers <= 1:
        return None
    return ProcessPoolExecutor(max_workers=workers, mp_context=multiprocessing.get_context("spawn"))


def check_arguments(args: argparse.Namespace) -> None:
    """Reject bad options before any work and before anything is written, each naming the flag
    and what is valid: ``--nodes`` (>= 2), ``--starts`` (>= 1), ``--workers`` (>= 1), ``--out``
    (a folder that can be made; not one holding an unfinished run unless ``--resume`` or
    ``--fresh`` says what to do with it). Raises :class:`~musclesim.errors.UsageError`."""
    if args.nodes < 2:
        raise UsageError(f"--nodes must be at least 2 (a node at t = 0 and one at t_f), "
                         f"got {args.nodes}")
    if args.starts < 1:
        raise UsageError(f"--starts must be at least 1, got {args.starts}")
    if args.workers is not None and args.workers < 1:
        raise UsageError(f"--workers must be at least 1, got {args.workers}")
    if getattr(args, "fresh", False) and args.resume:
        raise UsageError("--resume and --fresh exclude each other: --resume continues the "
                         "run in --out, --fresh discards it")
    out = Path(args.out)
    check_writable_folder(out, "--out")
    unfinished = unfinished_run(out)
    if unfinished and not (args.resume or getattr(args, "fresh", False)):
        raise UsageError(f"--out {out} holds the checkpoints of an unfinished run "
                         f"({unfinished}): rerun with --resume to continue it, or with --fresh "
                         "to discard it")


def check_writable_folder(out: Path, flag: str) -> None:
    """``out`` is a folder, or can be made as one (nothing is created here)."""
    if out.exists() and not out.is_dir():
        raise UsageError(f"{flag} {out}: is a file, not a folder")
    parent = out
    while not parent.exists():
        parent = parent.parent
    if not parent.is_dir():
        raise UsageError(f"{flag} {out}: {parent} is a file, so this folder cannot be made")
    if not os.access(parent, os.W_OK | os.X_OK):
        raise UsageError(f"{flag} {out}: cannot write in {parent}; give a folder you can "
                         "write to")


def checkpoint_files(out: str | Path) -> list[Path]:
    """The jump checkpoints in ``out``/checkpoints (what ``--resume`` continues from)."""
    return sorted((Path(out) / "checkpoints").glob("cmj*.json"))


def has_checkpoints(out: str | Path) -> bool:
    """Whether ``out``/checkpoints holds a jump checkpoint (``--resume`` can continue)."""
    return bool(checkpoint_files(out))


def unfinished_run(out: Path) -> str:
    """A description of the checkpoints in ``out``/checkpoints that no ``summary.json``
    written after them finishes ('' if there are none): such a run can be continued."""
    cks = checkpoint_files(out)
    if not cks:
        return ""
    newest = max(p.stat().st_mtime for p in cks)
    summary = out / "summary.json"
    if summary.is_file() and summary.stat().st_mtime >= newest:
        return ""
    when = time.strftime("%Y-%m-%d %H:%M", time.localtime(newest))
    return (f"{len(cks)} checkpoint file(s) in {out / 'checkpoints'}, the last written {when}, "
            "no summary.json after them")


def prepare_out(args: argparse.Namespace, *, echo=print) -> None:
    """Make ``--out`` once the inputs are valid; with ``--fresh`` discard its checkpoints; say
    so when ``--resume`` finds none."""
    out = Path(args.out)
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise UsageError(f"--out {out}: cannot create this folder ({exc.strerror or exc}); "
                         "give a folder you can write to") from None
    ck = out / "checkpoints"
    if getattr(args, "fresh", False) and ck.is_dir():
        gone = [p for p in ck.iterdir() if p.name.startswith("cmj")]
        for p in gone:
            p.unlink()
        if gone:
            echo(f"--fresh: discarded {len(gone)} checkpoint file(s) in {ck}")
    if args.resume and not has_checkpoints(out):
        echo(f"--resume: no checkpoints in {ck}; starting afresh")


def solve(model, *, out: str | Path, nodes: int = 21, quick: bool = False, starts: int = 1,
          seed: int = 0, workers: int | None = None, gradient: str = "exact",
          bang_bang: bool = False, resume: bool = False, verbose: bool = True) -> Solved:
    """:func:`musclesim.tasks.cmj.solve_cmj` (checkpoints in ``out``/checkpoints, multi-start
    on ``workers`` processes) and, with ``bang_bang``, the Eq. 31 comparator started from it."""
    from .strategy import solve_bang_bang_event, solve_cmj

    checkpoint = str(Path(out) / "checkpoints" / "cmj")
    executor = _executor(starts, workers)
    times: dict[str, float] = {}
    try:
        t0 = time.perf_counter()
        nodal = solve_cmj(model, nodes=nodes, quick=quick, starts=starts, seed=seed,
                          checkpoint=checkpoint, resume=resume, verbose=verbose,
                          executor=executor, gradient=gradient)
        times["nodal"] = time.perf_counter() - t0
    finally:
        if executor is not None:
            executor.shutdown()
    bang = None
    if bang_bang:
        t0 = time.perf_counter()
        bang = solve_bang_bang_event(model, nodal, verbose=verbose, checkpoint=checkpoint,
                                     resume=resume, steps=2100 if quick else None)
        times["bang_bang"] = time.perf_counter() - t0
    return Solved(nodal, bang, wall_times_s=times)


def write(out: str | Path, solved: Solved, *, allow_invalid: bool = False) -> dict[str, Path]:
    """Write the outputs (bang-bang ones in ``out``/bang_bang); return the paths by name."""
    out = Path(out)
    notes = {"solve_cmj_wall_times_s": solved.wall_times_s} if solved.wall_times_s else None
    paths = cmj_report.write_cmj_outputs(out, solved.nodal, comparison=solved.bang_bang,
                                         notes=notes)
    if solved.bang_bang is not None:
        bb = cmj_report.write_cmj_outputs(out / "bang_bang", solved.bang_bang,
                                          comparison=solved.nodal)
        paths.update({f"bang_bang/{k}": v for k, v in bb.items() if not k.startswith("comp")})
    _add_validation(paths["summary_json"], solved.nodal, allow_invalid=allow_invalid)
    if solved.bang_bang is not None:
        _add_validation(paths["bang_bang/summary_json"], solved.bang_bang,
                        allow_invalid=allow_invalid)
    return paths


def _add_validation(summary_path: Path, result, *, allow_invalid: bool = False) -> None:
    """Re-simulate the optimal controls with scipy Radau, audit the motion
    (:func:`musclesim.audit.audit`) and store both in the summary (``validation_radau``,
    ``audit``; with ``allow_invalid`` a failed audit is marked as kept on purpose).

    The Radau check: the jump height from a fine stiff reference integration of the same
    excitations must match the optimiser's within 5 mm.
    """
    import json

    from ...results.io import write_json
    from .strategy import checked

    if getattr(result, "audit", None) is None:  # solve_cmj returns results already checked
        result = checked(result)
    check, report = result.radau, result.audit
    summary = json.loads(summary_path.read_text(encoding="utf-8"))
    summary["validation_radau"] = check
    summary["audit"] = report.to_dict()
    if not report.passed and allow_invalid:
        summary["audit"]["kept_invalid_on_purpose"] = True
    write_json(summary, summary_path)
    summary_path.with_name("audit.txt").write_text(report.table() + "\n", encoding="utf-8")
    if "difference_at_tf_m" in check:
        log.info("Radau re-simulation: jump height %.4f m vs %.4f m (difference %.2f mm)",
                 check["jump_height_radau_at_tf_m"], check["jump_height_optimizer_m"],
                 1e3 * check["difference_at_tf_m"])


def table(paths: dict[str, Path]) -> str:
    """The summary table of the written results (both solutions with ``--bang-bang``), then
    each solution's audit table."""
    import json

    if "comparison_txt" in paths:
        text = paths["comparison_txt"].read_text(encoding="utf-8").rstrip()
    else:
        summary = json.loads(paths["summary_json"].read_text(encoding="utf-8"))
        text = cmj_report.comparison_table([(cmj_report.LABELS[summary["kind"]], summary)])
    for key in ("summary_json", "bang_bang/summary_json"):
        if key in paths and paths[key].with_name("audit.txt").is_file():
            title = "bang-bang (Eq. 31)" if key.startswith("bang") else "nodal (Eq. 32)"
            text += (f"\n\nPhysical-validity audit, {title} ({paths[key].parent}/audit.txt):\n"
                     + paths[key].with_name("audit.txt").read_text(encoding="utf-8").rstrip())
    return text


def audit_status(paths: dict[str, Path], *, allow_invalid: bool = False,
                 echo=print) -> int:
    """0 when every written solution passed its audit (or ``allow_invalid``), else 3; names the
    failing checks through ``echo``."""
    import json

    bad = []
    for key in ("summary_json", "bang_bang/summary_json"):
        if key in paths:
            a = json.loads(paths[key].read_text(encoding="utf-8")).get("audit", {})
            if not a.get("passed", False):
                bad.append(f"{paths[key].parent}: {', '.join(a.get('failed', ['no audit']))}")
    if not bad:
        return 0
    if allow_invalid:
        echo("WARNING: kept on purpose (--allow-invalid), physically invalid: " + "; ".join(bad))
        return 0
    echo("the result fails its physical-validity audit: " + "; ".join(bad)
         + " (outputs written for inspection; --allow-invalid keeps such a result)")
    return 3


def run(args: argparse.Namespace, *, echo=print) -> int:
    """Solve, write, and ``echo`` the table and the output paths; return the exit status."""
    from ...model.model import load_model

    check_arguments(args)
    model = load_model(getattr(args, "model", None))
    prepare_out(args, echo=echo)
    extras = (", quick" if args.quick else "") + (
        ", with the bang-bang comparator" if args.bang_bang else "")
    echo(f"solving the countermovement jump ({args.nodes} nodes per muscle{extras}, "
         f"{args.starts} start(s)); outputs in {args.out}")
    solved = solve(model, out=args.out, nodes=args.nodes,
                   quick=args.quick, starts=args.starts, seed=args.seed, workers=args.workers,
                   gradient=args.gradient, bang_bang=args.bang_bang, resume=args.resume)
    paths = write(args.out, solved, allow_invalid=args.allow_invalid)
    echo(table(paths))
    for name, p in paths.items():
        echo(f"  {name:28s} {p}")
    return audit_status(paths, allow_invalid=args.allow_invalid, echo=echo)
