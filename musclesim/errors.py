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
