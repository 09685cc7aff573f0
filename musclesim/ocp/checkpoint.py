"""Checkpoint and resume (no iteration of a long run is lost).

Two files per checkpoint path ``P``:

* ``P`` (JSON, rewritten atomically — written to ``P.tmp`` then ``os.replace``d — after an
  iteration at most every :data:`WRITE_INTERVAL_S` and when the run ends or is interrupted):
  format version, problem fingerprint, method settings, the scaled initial guess, and the history
  of iterations (z, J, constraint values, max violation, elapsed time).
* ``P.evals.jsonl`` (JSON lines, append-only, flushed and fsync'ed line by line): every shooting
  evaluation and every gradient, keyed by the exact bytes of the scaled parameter vector.

Resuming restarts the NLP from the same initial guess with the cache loaded: the optimiser is
deterministic, so it requests the same points, gets the cached (bit-identical) values without
integrating, and continues past the interruption exactly as the uninterrupted run would have. A
torn last line of the cache (process killed mid-write) is cut off; a checkpoint file that does
not read is moved aside (``P.corrupt``) and its stage restarts with the cache.
"""

from __future__ import annotations

import hashlib
import json
import logging
import math
import os
import time
from pathlib import Path
from typing import Any

import numpy as np

from musclesim.errors import MusclesimError

VERSION = 1
#: Least time between two rewrites of the JSON file (s). Every iteration rewrote it once, with
#: indentation (Python's pure-Python encoder): 5.5 s of a 27 s jump solve, growing with the
#: square of the iteration count. What a kill loses between two writes is replayed from the
#: evaluation cache, which is appended and fsync'ed at every evaluation.
WRITE_INTERVAL_S = 0.5
log = logging.getLogger("musclesim.ocp.checkpoint")


def zkey(zhat: np.ndarray) -> str:
    """Cache key of a scaled parameter vector: SHA-256 of its float64 bytes."""
    return hashlib.sha256(np.ascontiguousarray(zhat, dtype="<f8").tobytes()).hexdigest()


def _atomic_write(path: Path, text: str) -> None:
    tmp = path.with_name(path.name + ".tmp")
    with open(tmp, "w", encoding="utf-8") as fh:
        fh.write(text)
        fh.flush()
        os.fsync(fh.fileno())
    os.replace(tmp, path)


class Checkpoint:
    """The checkpoint of one run (see module docstring)."""

    def __init__(self, path: str | os.PathLike[str], header: dict[str, Any]) -> None:
        self.path = Path(path)
        self.cache_path = self.path.with_name(self.path.name + ".evals.jsonl")
        self.header = header
        self.iterations: list[dict[str, Any]] = []
        self.evaluations: dict[str, dict[str, Any]] = {}
        self.gradients: dict[str, dict[str, Any]] = {}
        self._fh = None
        self._written, self._pending = -math.inf, False

    # ----------------------------------------------------------------- lifecycle
    def start(self, *, resume: bool) -> None:
        """Begin a fresh checkpoint, or load an existing one when resuming."""
        self.path.parent.mkdir(parents=True, exist_ok=True)
        if resume:
            self._load()
        else:
            if self.cache_path.exists():
                self.cache_path.unlink()
            self.write()
        self._fh = open(self.cache_path, "a", encoding="utf-8")

    def close(self) -> None:
        """Write what is pending and close the cache (at the end of a run, also when it stops
        on an exception or Ctrl-C)."""
        if self._pending:
            self.write()
        if self._fh is not None:
            self._fh.close()
            self._fh = None

    def _load(self) -> None:
        if not self.path.exists():
            raise MusclesimError(
                f"{self.path}: no checkpoint to resume from; run once with resume=False"
            )
        try:
            data = json.loads(self.path.read_text(encoding="utf-8"))
            if not isinstance(data, dict) or "z0hat" not in data:
                raise ValueError("not a checkpoint")
        except (ValueError, UnicodeDecodeError) as exc:  # JSONDecodeError is a ValueError
            self._set_aside(exc)
            return
        if data.get("version") != VERSION:
            raise MusclesimError(f"{self.path}: checkpoint version {data.get('version')} "
                                 f"is not {VERSION}")
        for key in ("problem", "settings", "nz"):
            if data.get(key) != self.header.get(key):
                raise MusclesimError(
                    f"{self.path}: checkpoint was written for different {key} "
                    f"({data.get(key)!r} != {self.header.get(key)!r}); resume with the same "
                    f"problem and settings, or start afresh with resume=False"
                )
        self.header["z0hat"] = data["z0hat"]
        self.iterations = list(data.get("iterations", []))
        self._load_cache()

    def _set_aside(self, exc: Exception) -> None:
        """A checkpoint that does not read (empty, truncated, not JSON) is renamed to
        ``P.corrupt`` and named in a warning; the run starts this stage again from its initial
        guess with the evaluation cache, so the evaluations it had done are replayed."""
        aside = self.path.with_name(self.path.name + ".corrupt")
        os.replace(self.path, aside)
        log.warning("%s: the checkpoint does not read (%s); moved aside to %s, this stage "
                    "restarts from its initial guess (cached evaluations are replayed)",
                    self.path, str(exc).splitlines()[0] if str(exc) else type(exc).__name__,
                    aside.name)
        self.iterations = []
        self._load_cache()
        self.write()

    def _load_cache(self) -> None:
        """Read the evaluation cache; a torn last line (a killed run) is cut off the file, so
        that the lines this run appends start on a line of their own."""
        if not self.cache_path.exists():
            return
        raw = self.cache_path.read_bytes()
        whole = raw[: raw.rfind(b"\n") + 1]
        if len(whole) != len(raw):
            with open(self.cache_path, "r+b") as fh:
                fh.truncate(len(whole))
        for line in whole.decode("utf-8", "replace").splitlines():
            try:
                rec = json.loads(line)
                kind, key = rec.pop("type"), rec.pop("key")
            except (json.JSONDecodeError, KeyError, AttributeError, TypeError):
                continue  # a damaged line: that point is evaluated again
            target = self.evaluations if kind == "eval" else self.gradients
            target[key] = rec

    # ----------------------------------------------------------------- records
    def write(self) -> None:
        """Rewrite the JSON file atomically."""
        doc = dict(self.header, version=VERSION, iterations=self.iterations)
        _atomic_write(self.path, json.dumps(doc))  # no indent: the C encoder
        self._written, self._pending = time.monotonic(), False

    def _append(self, rec: dict[str, Any]) -> None:
        if self._fh is None:
            return
        self._fh.write(json.dumps(rec) + "\n")
        self._fh.flush()
        os.fsync(self._fh.fileno())

    def add_evaluation(self, key: str, rec: dict[str, Any]) -> None:
        self.evaluations[key] = rec
        self._append(dict(rec, type="eval", key=key))

    def add_gradient(self, key: str, rec: dict[str, Any]) -> None:
        self.gradients[key] = rec
        self._append(dict(rec, type="grad", key=key))

    def add_iteration(self, rec: dict[str, Any]) -> None:
        """Record an iteration (replayed iterations already on file are not duplicated)."""
        k = rec["iteration"]
        if k <= len(self.iterations):
            return
        self.iterations.append(rec)
        self._pending = True
        if time.monotonic() - self._written >= WRITE_INTERVAL_S:
            self.write()
