"""Checked command-line values a task's command shares: comma-separated names from a set and
comma-separated counts, each wrong entry named with what is valid (a :class:`UsageError`)."""

from __future__ import annotations

from collections.abc import Iterable

from .errors import UsageError, closest


def names_from(flag: str, text: str, valid: Iterable[str]) -> list[str]:
    """The comma-separated names of ``text`` (``flag``'s value), each one of ``valid``."""
    valid = list(valid)
    names = [c.strip() for c in text.split(",") if c.strip()]
    for c in names:
        if c not in valid:
            raise UsageError(f"{flag}: unknown name '{c}' {closest(c, valid)}; "
                             f"valid: {', '.join(valid)}")
    if not names:
        raise UsageError(f"{flag}: give at least one of {', '.join(valid)}")
    return names


def counts_from(flag: str, text: str) -> tuple[int, ...]:
    """The comma-separated positive integers of ``text`` (``flag``'s value), e.g. 20,40,80."""
    try:
        out = tuple(int(v) for v in text.split(","))
    except ValueError:
        raise UsageError(f"{flag} '{text}': give comma-separated counts, e.g. 20,40,80") from None
    if not out or min(out) < 1:
        raise UsageError(f"{flag} '{text}': every count must be >= 1")
    return out
