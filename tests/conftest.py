"""Shared fixtures: a small lift-off shooting of the shipped jumper (6 nodes, 800 steps, T = 1 s)
from the countermovement guess, on the casadi VM and, where a C compiler exists, native."""

from __future__ import annotations

import shutil
from pathlib import Path
from types import SimpleNamespace

import pytest

import musclesim as ms
from musclesim.native.compiled import compilation_enabled
from musclesim.tasks.cmj import countermovement_guess
from musclesim.tasks.liftoff import LiftoffShooting

LIFTOFF_NODES, LIFTOFF_STEPS, LIFTOFF_T = 6, 800, 1.0


@pytest.fixture(scope="session")
def liftoff_small() -> SimpleNamespace:
    model = ms.load_model()
    kw = dict(nodes=LIFTOFF_NODES, steps=LIFTOFF_STEPS)
    native = LiftoffShooting(model, native=True, **kw) if compilation_enabled() else None
    return SimpleNamespace(model=model, vm=LiftoffShooting(model, compile=False, **kw),
                           native=native, z0=countermovement_guess(model, LIFTOFF_NODES,
                                                                   LIFTOFF_T))


@pytest.fixture
def assets(tmp_path: Path) -> Path:
    """A copy of the shipped model files (assets/) in tmp_path, to break one thing in."""
    from _model_files import ASSETS

    dst = tmp_path / "assets"
    shutil.copytree(ASSETS, dst)
    return dst
