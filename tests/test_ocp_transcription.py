"""One interface for the three transcriptions (musclesim.ocp.transcription): transcribe picks
the implementation; for each, on the minimum-time double integrator (T* = 2 s, closed form),
the interface's derivatives equal central differences of its own evaluate, its bounds hold its
guess, and solve() through the front door reaches T*."""

import numpy as np
import pytest

pytest.importorskip("casadi")

from _ocp_problems import minimum_time  # noqa: E402

from musclesim.errors import MusclesimError  # noqa: E402
from musclesim.ocp import (  # noqa: E402
    DirectCollocation,
    MultipleShooting,
    ParameterOptimization,
    Transcription,
    solve,
    transcribe,
)
from musclesim.ocp.collocation import RadauCollocation  # noqa: E402
from musclesim.ocp.multiple_shooting import SegmentedShooting  # noqa: E402
from musclesim.ocp.single_shooting import SingleShooting  # noqa: E402

SHOOT = ParameterOptimization(nodes=10, steps=200, scheme="rk4", verbose=False, tol=1e-9,
                              parameterization="constant")
METHODS = {
    "single shooting": (SHOOT, SingleShooting, 5e-3),
    "multiple shooting": (MultipleShooting(segments=4, shooting=SHOOT), SegmentedShooting, 5e-3),
    "radau collocation": (DirectCollocation(intervals=20, controls="constant", verbose=False,
                                            tol=1e-9), RadauCollocation, 5e-3),
}


def _flat(groups, kinds):
    return np.concatenate([np.asarray(groups[k], float).ravel() for k in kinds])


@pytest.mark.parametrize("name", list(METHODS))
def test_interface_derivatives_equal_central_differences_of_evaluate(name):
    method, cls, _ = METHODS[name]
    tr = transcribe(minimum_time(), method)
    assert isinstance(tr, cls) and isinstance(tr, Transcription) and tr.name == name
    lb, ub = tr.bounds()
    w = tr.guess(None)
    assert w.size == tr.nw and np.all(w >= lb) and np.all(w <= ub)
    rng = np.random.default_rng(1)
    w = np.clip(w + 0.05 * rng.standard_normal(w.size) * np.maximum(1, np.abs(w)), lb, ub)
    kinds = list(tr.constraint_kinds())
    dJ, dc = tr.derivatives(w)
    dc = dc.toarray() if hasattr(dc, "toarray") else np.asarray(dc)
    J0, g0 = tr.evaluate(w)
    assert dc.shape == (_flat(g0, kinds).size, tr.nw)
    for i in rng.choice(tr.nw, size=min(tr.nw, 12), replace=False):
        h = 1e-6 * max(1.0, abs(w[i]))
        wp, wm = w.copy(), w.copy()
        wp[i] += h
        wm[i] -= h
        (Jp, gp), (Jm, gm) = tr.evaluate(wp), tr.evaluate(wm)
        np.testing.assert_allclose(dJ[i], (Jp - Jm) / (2 * h), rtol=1e-5, atol=1e-7)
        np.testing.assert_allclose(dc[:, i], (_flat(gp, kinds) - _flat(gm, kinds)) / (2 * h),
                                   rtol=1e-5, atol=1e-6)


@pytest.mark.parametrize("name", list(METHODS))
def test_front_door_reaches_the_minimum_time(name):
    method, _, tol = METHODS[name]
    sol = solve(minimum_time(), method)
    assert sol.success, sol.message
    assert abs(sol.tf - 2.0) < tol and abs(sol.J - 2.0) < tol


def test_transcribe_names_what_it_cannot_take():
    with pytest.raises(MusclesimError, match="ParameterOptimization, MultipleShooting or "
                                             "DirectCollocation"):
        transcribe(minimum_time(), "radau")
