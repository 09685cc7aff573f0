"""Trajectories to and from files: CSV, OpenSim Storage (``.sto``), and JSON summaries.

CSV convention (``write_csv`` / ``read_csv``)
    * line 1 is the header: the signal names exactly as the :class:`Trajectory` names them
      (``time``, ``q/knee``, ``qdot/knee``, ``activation/VAS``, ``tendon_force/VAS``,
      ``excitation/VAS``, then any 1-D ``extra`` signals), comma-separated;
    * column 1 is ``time``; every following line is one time sample;
    * every value is in SI units, as musclesim uses them inside: ``q/*`` rad, ``qdot/*`` rad/s,
      ``activation/*`` and ``excitation/*`` dimensionless (0..1), ``tendon_force/*`` N, time s;
    * no comment lines, no units row, so any CSV reader (``numpy.loadtxt(skiprows=1)``, pandas,
      a spreadsheet) reads it as is. Events (e.g. lift-off) are not stored in the CSV; put them
      in the JSON summary (``write_json``).

``.sto`` convention (``write_sto`` / ``read_sto``): OpenSim Storage version 1::

    <name>
    version=1
    nRows=<N>
    nColumns=<M, time included>
    inDegrees=yes
    musclesim_degrees_columns=q/mtp,q/ankle,...,qdot/hip
    event_liftoff=0.2169
    endheader
    time<TAB>q/mtp<TAB>...
    0<TAB>-0.17<TAB>...

    With ``inDegrees=yes`` (the default) the rotational columns, ``q/*`` (deg) and ``qdot/*``
    (deg/s), are converted from rad, as OpenSim expects of a states/motion file; every other
    column stays SI. ``musclesim_degrees_columns`` names the converted columns, so that
    ``read_sto`` converts back exactly those; ``event_<name>`` lines carry the trajectory's
    events. OpenSim ignores header keys it does not know.

    Times in every OpenSim table musclesim writes (``write_sto``, the ``.mot``/``.sto`` of
    :mod:`musclesim.exchange.osim_files`, :func:`musclesim.exchange.moco.write_moco_trajectory`)
    increase by more than :data:`TIME_TOLERANCE` (1e-6 s) from row to row:
    :func:`distinct_times` drops a sample that close to the one before it, keeping the event
    samples (e.g. lift-off, appended 1e-9 s after a grid point by the simulators) and the last
    one. OpenSim differentiates tables over time, and its inverse dynamics prints times with
    8 decimals: two rows 1.3e-9 s apart come out with one time twice. CSV files keep every
    sample.

Reading back needs the model's names to sort columns into states and controls: with
``model`` given, every ``model.state_names`` and ``model.control_names`` column must be present
(a :class:`~musclesim.errors.ModelFileError` names the ones missing) and other columns become
``extra`` signals; without a model, columns are sorted by their prefix (``q/``, ``qdot/``,
``activation/``, ``tendon_force/`` are states, ``excitation/`` controls). Errors name the file,
the row (the line number in the file, 1-based) and the column.
"""

from __future__ import annotations

import csv
import dataclasses
import json
import logging
import math
from collections.abc import Iterable, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from ..errors import ModelFileError, closest
from ..trajectory import Trajectory

log = logging.getLogger("musclesim.results.io")

STATE_PREFIXES = ("q/", "qdot/", "activation/", "tendon_force/")
CONTROL_PREFIXES = ("excitation/",)
ROTATIONAL_PREFIXES = ("q/", "qdot/")  # every joint of a musclesim skeleton is revolute
TRAJECTORY_FILES = ("trajectories.csv", "trajectories.sto")


TIME_TOLERANCE = 1e-6
"""s: consecutive rows of an OpenSim table are further apart than this (:func:`distinct_times`).
*Our choice*: far above the simulators' event offsets (1e-9 s), far below any time step a
musclesim trajectory is sampled at (>= 1e-4 s), and 100 times OpenSim's printed time
resolution (its inverse dynamics writes times with 8 decimals, 1e-8 s)."""


# --- writing -------------------------------------------------------------------------------
def distinct_times(t: Sequence[float] | np.ndarray, events: dict[str, float] | None = None, *,
                   tol: float = TIME_TOLERANCE) -> np.ndarray:
    """Indices of the samples of an OpenSim table: each more than ``tol`` after the one before.

    The rule, in one place for every OpenSim table musclesim writes: the sample nearest each
    event time (within ``tol``) and the last sample are *kept*; any other sample within ``tol``
    of (or not after) the sample kept before it, or within ``tol`` before a kept one, is
    dropped. So a lift-off sample 1e-9 s after a grid point replaces the grid point, with its
    own values. Two kept samples within ``tol`` (two events that close): the first is kept.
    """
    t = np.asarray(t, float).reshape(-1)
    if not (tol >= 0.0 and math.isfinite(tol)):
        raise ValueError(f"tol = {tol!r}: give a finite tolerance >= 0 (s)")
    n = len(t)
    pinned = {n - 1} if n else set()
    for te in (events or {}).values():
        if n and math.isfinite(float(te)):
            i = int(np.argmin(np.abs(t - float(te))))
            if abs(t[i] - float(te)) <= tol:
                pinned.add(i)
    keep: list[int] = []
    for i in range(n):
        if i in pinned:
            while keep and keep[-1] not in pinned and t[i] - t[keep[-1]] <= tol:
                keep.pop()
            if keep and t[i] - t[keep[-1]] <= tol:
                continue
            keep.append(i)
        elif not keep or t[i] - t[keep[-1]] > tol:
            keep.append(i)
    if len(keep) < n:
        log.info("dropped %d sample(s) within %g s of a neighbour (OpenSim table times must "
                 "increase): %s", n - len(keep), tol,
                 ", ".join(repr(float(t[i])) for i in sorted(set(range(n)) - set(keep))[:5]))
    return np.asarray(keep, int)


def _columns_for_writing(traj: Trajectory) -> dict[str, np.ndarray]:
    n = len(traj.t)
    cols: dict[str, np.ndarray] = {"time": np.asarray(traj.t, float)}
    for i, name in enumerate(traj.state_names):
        cols[name] = np.asarray(traj.x[:, i], float)
    for i, name in enumerate(traj.control_names):
        cols[name] = np.asarray(traj.u[:, i], float)
    for name, values in traj.extra.items():
        v = np.asarray(values, float)
        if v.shape != (n,):
            log.warning("extra signal '%s' has shape %s, not (%d,): not written", name, v.shape, n)
            continue
        if name in cols:
            log.warning("extra signal '%s' duplicates a state/control name: not written", name)
            continue
        cols[name] = v
    return cols


def _fmt(v: float) -> str:
    """Shortest text that reads back to the same float."""
    return repr(float(v))


def write_csv(traj: Trajectory, path: str | Path) -> Path:
    """Write ``traj`` as CSV (header = names, column 1 = time, SI units; see module doc)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    cols = _columns_for_writing(traj)
    table = np.column_stack(list(cols.values()))
    with path.open("w", newline="") as f:
        w = csv.writer(f, lineterminator="\n")
        w.writerow(cols.keys())
        for row in table:
            w.writerow([_fmt(v) for v in row])
    log.info("wrote %s (%d rows, %d columns)", path, table.shape[0], table.shape[1])
    return path


def rotational_columns(names: Iterable[str]) -> list[str]:
    """The columns written in degrees when ``inDegrees=yes``: joint angles and speeds."""
    return [n for n in names if n.startswith(ROTATIONAL_PREFIXES)]


def write_sto(traj: Trajectory, path: str | Path, *, in_degrees: bool = True,
              name: str | None = None) -> Path:
    """Write ``traj`` as an OpenSim Storage (version 1) file, tab-separated, ``time`` first.

    With ``in_degrees`` the ``q/*`` columns are written in deg and ``qdot/*`` in deg/s (the
    header line ``musclesim_degrees_columns`` lists them); all other columns stay SI. Samples
    closer than :data:`TIME_TOLERANCE` to their neighbour are dropped (:func:`distinct_times`).
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    keep = distinct_times(traj.t, traj.events)
    cols = {k: v[keep] for k, v in _columns_for_writing(traj).items()}
    converted = rotational_columns(cols) if in_degrees else []
    for c in converted:
        cols[c] = np.degrees(cols[c])
    table = np.column_stack(list(cols.values()))
    header = [name or path.stem, "version=1", f"nRows={table.shape[0]}",
              f"nColumns={table.shape[1]}", f"inDegrees={'yes' if in_degrees else 'no'}"]
    if converted:
        header.append("musclesim_degrees_columns=" + ",".join(converted))
    header += [f"event_{k}={_fmt(v)}" for k, v in traj.events.items()]
    header.append("endheader")
    with path.open("w", newline="") as f:
        f.write("\n".join(header) + "\n")
        f.write("\t".join(cols) + "\n")
        for row in table:
            f.write("\t".join(_fmt(v) for v in row) + "\n")
    log.info("wrote %s (%d rows, %d columns, degrees: %s)", path, table.shape[0],
             table.shape[1], ", ".join(converted) or "none")
    return path


def write_trajectory(traj: Trajectory, path: str | Path) -> Path:
    """Write CSV or ``.sto`` according to the file suffix."""
    suffix = Path(path).suffix.lower()
    if suffix == ".csv":
        return write_csv(traj, path)
    if suffix in (".sto", ".mot"):
        return write_sto(traj, path)
    raise ValueError(f"{path}: unknown trajectory format '{suffix}'; valid: .csv, .sto")


# --- reading -------------------------------------------------------------------------------
def _parse_table(file: str, labels: Sequence[str], rows: Iterable[tuple[int, Sequence[str]]],
                 label_row: int) -> tuple[dict[str, np.ndarray], np.ndarray]:
    """Validate labels and numeric rows; return columns by label and each row's line number."""
    labels = [s.strip() for s in labels]
    if not labels or labels == [""]:
        raise ModelFileError(file, "no column names", row=label_row)
    for i, lab in enumerate(labels):
        if not lab:
            raise ModelFileError(file, f"column {i + 1} has no name", row=label_row)
    seen: set[str] = set()
    for lab in labels:
        if lab in seen:
            raise ModelFileError(file, "duplicate column name", row=label_row, field=lab)
        seen.add(lab)
    data: list[list[float]] = []
    line_numbers: list[int] = []
    for line_no, cells in rows:
        if not cells or (len(cells) == 1 and not cells[0].strip()):
            continue  # blank line
        if len(cells) != len(labels):
            raise ModelFileError(file, f"{len(cells)} values for {len(labels)} columns",
                                 row=line_no)
        values = []
        for lab, cell in zip(labels, cells, strict=True):
            try:
                v = float(cell)
            except ValueError:
                raise ModelFileError(file, f"'{cell.strip()}' is not a number", row=line_no,
                                     field=lab) from None
            if math.isnan(v):
                raise ModelFileError(file, "value is NaN", row=line_no, field=lab)
            if math.isinf(v):
                raise ModelFileError(file, "value is infinite", row=line_no, field=lab)
            values.append(v)
        data.append(values)
        line_numbers.append(line_no)
    if not data:
        raise ModelFileError(file, "no data rows after the column names", row=label_row)
    table = np.array(data)
    return {lab: table[:, j] for j, lab in enumerate(labels)}, np.array(line_numbers)


def _check_file(path: str | Path) -> Path:
    path = Path(path)
    if not path.exists():
        raise ModelFileError(str(path), "no such file")
    if path.is_dir():
        raise ModelFileError(str(path), "is a folder, not a trajectory file")
    return path


def read_csv(path: str | Path, model=None) -> Trajectory:
    """Read a CSV written by :func:`write_csv` (see the module doc for the convention)."""
    path = _check_file(path)
    with path.open(newline="") as f:
        lines = list(csv.reader(f))
    if not lines:
        raise ModelFileError(str(path), "empty file", row=1)
    cols, rows = _parse_table(str(path), lines[0],
                              ((i + 2, cells) for i, cells in enumerate(lines[1:])), label_row=1)
    return _assemble(str(path), cols, model, label_row=1, rows=rows)


def _split(line: str) -> list[str]:
    return line.rstrip("\r\n").split("\t") if "\t" in line else line.split()


def read_sto_header(path: str | Path) -> tuple[str, dict[str, str], int]:
    """Parse a Storage header: (name, {key: value}, line number of ``endheader``)."""
    path = _check_file(path)
    with path.open() as f:
        lines = f.read().splitlines()
    return _parse_sto_header(str(path), lines)


def _parse_sto_header(file: str, lines: list[str]) -> tuple[str, dict[str, str], int]:
    if not lines:
        raise ModelFileError(file, "empty file", row=1)
    for i, line in enumerate(lines):
        if line.strip().lower() == "endheader":
            end = i
            break
    else:
        raise ModelFileError(file, "no 'endheader' line: not an OpenSim Storage file")
    name = lines[0].strip() if "=" not in lines[0] else ""
    meta: dict[str, str] = {}
    for line in lines[:end]:
        if "=" in line:
            key, _, value = line.partition("=")
            meta[key.strip()] = value.strip()
    return name, meta, end + 1


def read_sto(path: str | Path, model=None) -> Trajectory:
    """Read an OpenSim Storage file (``.sto``/``.mot``), converting degrees back to rad.

    The converted columns are those listed in ``musclesim_degrees_columns`` when present,
    otherwise (a file from elsewhere, ``inDegrees=yes``) every ``q/*`` and ``qdot/*`` column.
    """
    path = _check_file(path)
    file = str(path)
    with path.open() as f:
        lines = f.read().splitlines()
    _, meta, end_line = _parse_sto_header(file, lines)
    if end_line >= len(lines):
        raise ModelFileError(file, "no column names after 'endheader'", row=end_line + 1)
    label_row = end_line + 1
    cols, rows = _parse_table(file, _split(lines[end_line]),
                              ((label_row + 1 + i, _split(s)) for i, s in
                               enumerate(lines[end_line + 1:])), label_row=label_row)
    n = len(next(iter(cols.values())))
    for key, actual in (("nRows", n), ("nColumns", len(cols))):
        if key in meta:
            try:
                declared = int(meta[key])
            except ValueError:
                raise ModelFileError(file, f"'{meta[key]}' is not an integer",
                                     field=key) from None
            if declared != actual:
                raise ModelFileError(file, f"header says {key}={declared} but the table has "
                                     f"{actual}", field=key)
    in_degrees = meta.get("inDegrees", "no").strip().lower()
    if in_degrees not in ("yes", "no"):
        raise ModelFileError(file, f"'{meta['inDegrees']}' is not yes/no", field="inDegrees",
                             valid="yes, no")
    if in_degrees == "yes":
        listed = meta.get("musclesim_degrees_columns")
        names = [s for s in listed.split(",") if s] if listed is not None else \
            rotational_columns(cols)
        for c in names:
            if c in cols:
                cols[c] = np.radians(cols[c])
    events = {}
    for key, value in meta.items():
        if key.startswith("event_"):
            try:
                events[key[len("event_"):]] = float(value)
            except ValueError:
                raise ModelFileError(file, f"'{value}' is not a number", field=key) from None
    return _assemble(file, cols, model, label_row=label_row, rows=rows, events=events)


def read_trajectory(path: str | Path, model=None) -> Trajectory:
    """Read a trajectory CSV or ``.sto`` (by suffix); sort columns by ``model``'s names."""
    path = Path(path)
    suffix = path.suffix.lower()
    if suffix == ".csv":
        return read_csv(path, model)
    if suffix in (".sto", ".mot"):
        return read_sto(path, model)
    _check_file(path)
    raise ModelFileError(str(path), f"unknown trajectory format '{suffix}'",
                         valid=".csv, .sto, .mot")


def find_trajectory(results: str | Path) -> Path:
    """The trajectory file in a results folder (or ``results`` itself if it is a file).

    Looks for ``trajectories.csv``, then ``trajectories.sto``, then a single ``*.sto``.
    """
    results = Path(results)
    if not results.exists():
        raise ModelFileError(str(results), "no such file or folder")
    if results.is_file():
        return results
    for name in TRAJECTORY_FILES:
        if (results / name).is_file():
            return results / name
    stos = sorted(results.glob("*.sto"))
    if len(stos) == 1:
        return stos[0]
    if len(stos) > 1:
        raise ModelFileError(str(results), "several .sto files and no trajectories.csv: pass "
                             "one file", valid=", ".join(p.name for p in stos))
    raise ModelFileError(str(results), "no trajectory in this folder: looked for "
                         + ", ".join(TRAJECTORY_FILES) + " or a single *.sto")


def _assemble(file: str, cols: dict[str, np.ndarray], model, *, label_row: int,
              rows: np.ndarray, events: dict[str, float] | None = None) -> Trajectory:
    if "time" not in cols:
        raise ModelFileError(file, f"no 'time' column {closest('time', cols)}".strip(),
                             row=label_row, field="time")
    t = cols["time"]
    bad = np.flatnonzero(np.diff(t) <= 0)
    if bad.size:
        raise ModelFileError(file, f"time does not increase ({t[bad[0]]!r} then "
                             f"{t[bad[0] + 1]!r})", row=int(rows[bad[0] + 1]),
                             field="time")
    if model is not None:
        state_names = tuple(model.state_names)
        control_names = tuple(model.control_names)
        missing = [n for n in (*state_names, *control_names) if n not in cols]
        if missing:
            shown = ", ".join(f"'{m}'" for m in missing[:8])
            more = f" and {len(missing) - 8} more" if len(missing) > 8 else ""
            raise ModelFileError(
                file, f"the model's column(s) {shown}{more} are missing "
                f"({len(missing)} of {len(state_names) + len(control_names)})",
                row=label_row, field=missing[0])
    else:
        state_names = tuple(c for p in STATE_PREFIXES for c in cols if c.startswith(p))
        control_names = tuple(c for c in cols if c.startswith(CONTROL_PREFIXES))
    known = {"time", *state_names, *control_names}
    n = len(t)
    x = np.column_stack([cols[c] for c in state_names]) if state_names else np.empty((n, 0))
    u = np.column_stack([cols[c] for c in control_names]) if control_names else \
        np.empty((n, 0))
    extra = {c: v for c, v in cols.items() if c not in known}
    return Trajectory(t, x, u, state_names, control_names, extra, dict(events or {}))


# --- JSON --------------------------------------------------------------------------------------
def to_jsonable(obj: Any) -> Any:
    """Convert numpy arrays/scalars, paths, dataclasses, tuples and sets to plain JSON types.

    Non-finite floats (NaN, ±inf) become ``null`` so the file is strict JSON.
    """
    if isinstance(obj, dict):
        return {str(k): to_jsonable(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple, set, frozenset)):
        return [to_jsonable(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return to_jsonable(obj.tolist())
    if isinstance(obj, np.generic):
        return to_jsonable(obj.item())
    if isinstance(obj, float):
        return obj if math.isfinite(obj) else None
    if isinstance(obj, (bool, int, str)) or obj is None:
        return obj
    if isinstance(obj, Path):
        return str(obj)
    if dataclasses.is_dataclass(obj) and not isinstance(obj, type):
        return to_jsonable(dataclasses.asdict(obj))
    if isinstance(obj, complex):
        return {"real": to_jsonable(obj.real), "imag": to_jsonable(obj.imag)}
    raise TypeError(f"cannot write {type(obj).__name__} to JSON")


def write_json(summary: dict, path: str | Path) -> Path:
    """Write ``summary`` as indented, strict JSON (numpy-safe; NaN/inf → null)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    text = json.dumps(to_jsonable(summary), indent=2, allow_nan=False)
    path.write_text(text + "\n")
    log.info("wrote %s", path)
    return path
