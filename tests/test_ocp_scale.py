"""The casadi backend at the size of the jumping problem: 24 states, 8 controls x 21 nodes + t_f
(169 variables), 2000 fixed steps: one evaluation and one exact gradient well under a second."""

from __future__ import annotations

import importlib.util
import time
from pathlib import Path

import numpy as np
import pytest

from musclesim.ocp import ParameterOptimization
from musclesim.ocp.transcription import transcribe

_spec = importlib.util.spec_from_file_location(
    "bench_ocp", Path(__file__).resolve().parents[1] / "benchmarks" / "bench_ocp.py")
bench = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(bench)


def _timed(fn):
    fn()
    t0 = time.perf_counter()
    out = fn()
    return out, time.perf_counter() - t0


@pytest.mark.parametrize("steps", [2000, pytest.param(8000, marks=pytest.mark.slow)])
def test_169_variables_evaluation_and_exact_gradient_are_fast(steps: int) -> None:
    m = ParameterOptimization(nodes=21, steps=steps, gradient="exact", verbose=False)
    _t = transcribe(bench.synthetic_muscle_problem(), m)
    tr, sh = _t.layout, _t.shooting
    assert tr.nz == 169 and tr.n_grid_steps == steps
    z = np.r_[np.full(168, 0.3), 1.0]
    ev, t_eval = _timed(lambda: sh.evaluate(z[None, :]))
    (J, c, g, Jc), t_grad = _timed(lambda: sh.exact(z))
    assert ev.ok[0] and np.isfinite(g).all() and np.isfinite(Jc).all()
    limit = 1.0 if steps == 2000 else 3.0
    assert t_eval < 0.25 * limit and t_grad < limit, (t_eval, t_grad)
    # the AD gradient agrees with a central difference along a random direction
    d = np.random.default_rng(1).standard_normal(169) * 1e-3
    d[-1] = 1e-3
    h = 1e-3
    Jp = sh.evaluate((z + h * d)[None, :]).J[0]
    Jm = sh.evaluate((z - h * d)[None, :]).J[0]
    assert (Jp - Jm) / (2 * h) == pytest.approx(g @ d, rel=1e-5, abs=1e-9)
