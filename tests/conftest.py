"""Shared fixtures: the shipped jumper model, and the small countermovement-jump problem (6 nodes,
800 steps, T = 1 s, from the countermovement guess) with a loop-engine method (casadi VM) and,
where compilation is enabled, a compiled-engine method (C sweeps)."""

from __future__ import annotations

import os
import shutil
from functools import cached_property
from pathlib import Path

import numpy as np
import pytest

import musclesim as ms
from musclesim.native.compiled import compilation_enabled
from musclesim.tasks import cmj as C

JUMP_NODES, JUMP_STEPS, JUMP_T = 6, 800, 1.0

# Kernels not yet optimised on this machine run as their fast (-O0) builds for the whole test
# session, and no optimised build is started in the background (each costs ~18 s of a core, while
# most tests use a kernel for a second; the two builds are bit-identical, which
# tests/test_sweeps_builds.py checks with its own setting). Set before any kernel is built, so
# that subprocesses (examples, workers) inherit it; a value set by the caller is kept.
os.environ.setdefault("MUSCLESIM_BACKGROUND_BUILD", "fast")


@pytest.fixture(scope="session")
def model() -> ms.Model:
    """The shipped jumper (built once per session; test modules may define their own)."""
    return ms.load_model()


class SmallJump:
    """The small jump problem, its methods and (built on first use) their step shootings.

    ``problem``: the EventTime problem of :func:`musclesim.tasks.cmj.build_problem` on the
    horizon T; ``loop`` / ``compiled``: :func:`musclesim.tasks.cmj.method` on each engine
    (``compiled`` is None without compilation); ``sh_loop`` / ``sh_compiled``: their
    :class:`musclesim.ocp.step_shooting.StepShooting` (one shared step map per problem).
    """

    nodes, steps, T = JUMP_NODES, JUMP_STEPS, JUMP_T

    def __init__(self, model: ms.Model) -> None:
        self.model = model
        self.cmj = C.build_problem(model).with_horizon(self.T)
        self.problem = self.cmj.problem
        self.z0 = C.countermovement_guess(model, self.nodes, self.T)
        self.loop = self.method("loop")
        self.compiled = self.method("compiled") if compilation_enabled() else None

    def method(self, engine: str, **kw):
        """:func:`musclesim.tasks.cmj.method` at this size (quiet) on ``engine``."""
        return C.method(self.model, nodes=self.nodes, steps=self.steps, verbose=False,
                        engine=engine, **kw)

    @cached_property
    def sh_loop(self):
        from musclesim.ocp.transcription import transcribe

        return transcribe(self.problem, self.loop).shooting

    @cached_property
    def sh_compiled(self):
        from musclesim.ocp.transcription import transcribe

        if self.compiled is None:
            pytest.skip("needs a C compiler")
        return transcribe(self.problem, self.compiled).shooting

    def clipped_z0(self) -> np.ndarray:
        """z0 with its controls clipped into [0, 1] (a start inside the bounds)."""
        z = self.z0.copy()
        z[:-1] = np.clip(z[:-1], 0.0, 1.0)
        return z


@pytest.fixture(scope="session")
def jump_small(model) -> SmallJump:
    return SmallJump(model)


@pytest.fixture
def assets(tmp_path: Path) -> Path:
    """A copy of the shipped model files (assets/) in tmp_path, to break one thing in."""
    from _model_files import ASSETS

    dst = tmp_path / "assets"
    shutil.copytree(ASSETS, dst)
    return dst
