"""The package's own exceptions. Every input error names the file, the row and the field."""

from __future__ import annotations

import difflib
from collections.abc import Iterable


class MusclesimError(Exception):
    """Base class of every error musclesim raises on purpose."""


class ModelFileError(MusclesimError, ValueError):
    """A model file (URDF, muscle table, model TOML, trajectory) is missing or malformed.

    The message always reads ``<file>[, row N][, field 'F']: <problem>[; valid: ...]``.
    """

    def __init__(
        self,
        file: str,
        problem: str,
        *,
        row: int | None = None,
        field: str | None = None,
        valid: str | None = None,
    ) -> None:
        self.file, self.row, self.field, self.problem, self.valid = file, row, field, problem, valid
        where = str(file)
        if row is not None:
            where += f", row {row}"
        if field is not None:
            where += f", field '{field}'"
        msg = f"{where}: {problem}"
        if valid:
            msg += f"; valid: {valid}"
        super().__init__(msg)


class EquilibriumError(MusclesimError):
    """A static procedure (standing state, isometric equilibrium) has no admissible solution."""


class IntegrationError(MusclesimError):
    """A forward integration produced non-finite states."""


def closest(name: str, choices: Iterable[str]) -> str:
    """Suggest the closest of ``choices`` to ``name`` (for error messages)."""
    choices = list(choices)
    hit = difflib.get_close_matches(name, choices, n=1, cutoff=0.0)
    return f"did you mean '{hit[0]}'?" if hit else ""


class UsageError(MusclesimError, ValueError):
    """A command-line flag or an argument of a public call is invalid (the message names it and
    what is valid)."""


# --- exit statuses, the same in every entry point ------------------------------------------------
EXIT_OK = 0
EXIT_FAILED = 1  # the work itself failed (a solve, an integration)
EXIT_BAD_INPUT = 2  # a flag, a model file or another input is invalid (argparse's status too)
EXIT_AUDIT = 3  # the result was written but fails its physical-validity audit
EXIT_INTERRUPTED = 130  # Ctrl-C (128 + SIGINT, the shell's convention)


def exit_status(exc: BaseException) -> int:
    """The exit status of a command that stopped on ``exc``."""
    if isinstance(exc, KeyboardInterrupt):
        return EXIT_INTERRUPTED
    if isinstance(exc, (ModelFileError, UsageError)):
        return EXIT_BAD_INPUT
    return EXIT_FAILED


def guarded(prog: str, run, *, resumable=False) -> int:
    """Call ``run()`` (returning an exit status) the way every musclesim command does: a
    :class:`MusclesimError` becomes one line ``<prog>: error: <message>`` on stderr and the
    status of :func:`exit_status`; Ctrl-C one line ``<prog>: interrupted`` (with
    ``resumable`` true, or a callable that finds checkpoints on disk: "; rerun with --resume
    to continue") and 130.
    Anything else is a bug and keeps its traceback."""
    import sys

    try:
        return run()
    except MusclesimError as exc:
        print(f"{prog}: error: {exc}", file=sys.stderr, flush=True)
        return exit_status(exc)
    except KeyboardInterrupt:
        can = resumable() if callable(resumable) else resumable
        hint = "; rerun with --resume to continue" if can else ""
        print(f"\n{prog}: interrupted{hint}", file=sys.stderr, flush=True)
        return EXIT_INTERRUPTED
