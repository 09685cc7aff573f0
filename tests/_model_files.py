"""Helpers of the tests that edit copies of the model files or sample postures (the ``assets``
fixture itself is in ``conftest.py``)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

import musclesim as ms
from musclesim.errors import ModelFileError
from musclesim.model.description import default_model_file

ASSETS = default_model_file().parent


def edit(path: Path, old: str, new: str) -> None:
    """Replace the one occurrence of ``old`` in ``path``."""
    text = path.read_text(encoding="utf-8")
    assert text.count(old) == 1, f"{old!r} not unique in {path}"
    path.write_text(text.replace(old, new), encoding="utf-8")


def line_of(path: Path, needle: str) -> int:
    """The first line (1-based) of ``path`` holding ``needle``."""
    for n, line in enumerate(path.read_text(encoding="utf-8").splitlines(), start=1):
        if needle in line:
            return n
    raise AssertionError(f"{needle!r} not in {path}")


def check(err: ModelFileError, file: Path, row: int | None, field: str, *words: str) -> None:
    """``err`` names ``file``, ``row`` (None: no row) and ``field``, and holds ``words``."""
    msg = str(err)
    assert err.file == str(file) and str(file) in msg, msg
    assert err.row == row, msg
    if row is not None:
        assert f"row {row}" in msg, msg
    assert err.field == field and f"field '{field}'" in msg, msg
    for w in words:
        assert w in msg, f"{w!r} not in {msg!r}"


def load_error(assets: Path) -> ModelFileError:
    """The ModelFileError that loading ``assets/jumper.toml`` raises."""
    with pytest.raises(ModelFileError) as info:
        ms.load_model(assets / "jumper.toml")
    return info.value


def postures(model, n: int = 6, seed: int = 7) -> list[np.ndarray]:
    """The standing posture and n − 1 random postures inside the joint ranges."""
    r = model.joint_ranges
    lo = np.array([r[j].lower for j in model.joint_names])
    up = np.array([r[j].upper for j in model.joint_names])
    rng = np.random.default_rng(seed)
    return [model.standing_state()[:4]] + [lo + (up - lo) * rng.uniform(0.02, 0.98, 4)
                                           for _ in range(n - 1)]
