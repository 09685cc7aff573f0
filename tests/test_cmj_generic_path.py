"""The jump through the generic front door equals the task-specific lift-off stack it replaced.

``tests/data/liftoff_reference.json`` holds J (Eq. 33 at the lift-off event) and its exact
gradient at three parameter vectors, computed by ``musclesim/tasks/liftoff.py`` (native C sweeps,
4200 steps) as it was at the commit named in the file, before that module was deleted: two nodal
points
(21 nodes per muscle, T = 1 s and a perturbed point on T = 0.6 s) and one bang-bang point of the
Eq. 31 model (one pulse per muscle). The generic path (``tasks.cmj.build_problem``: an EventTime
problem, the step map, the compiled engine, ``Adjoint()``) must give the same J and dJ/dz, and
the same path-constraint integral P (Eqs. 12-15, the left rectangle rule of both), to 1e-10
relative (these points are deliberately infeasible, so P is far from zero), and dP/dz to 5e-8
(measured: 2e-9, 8e-10 and 1e-15, against 1e-12 for dJ/dz; since the model's kinks are written
as relu/step/clip for the smoothed twin, 1.6e-8 on the first point: the two step functions are
different compiled C code; why dP/dz differs more than dJ/dz was not investigated).
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from musclesim.model import limits
from musclesim.ocp import evaluate_gradient
from musclesim.tasks import cmj as C

REFERENCE = json.loads((Path(__file__).parent / "data" / "liftoff_reference.json").read_text())


@pytest.mark.parametrize("case", REFERENCE["cases"], ids=[c["name"] for c in REFERENCE["cases"]])
def test_generic_path_equals_the_old_liftoff_stack(model, case, monkeypatch) -> None:
    z = np.asarray(case["z"], float)
    if case["kind"] == "linear":
        m = model
        meth = C.method(m, nodes=case["nodes"], steps=REFERENCE["steps"], verbose=False)
    else:
        m = model.with_activation("eq31")
        meth = C.method(m, steps=REFERENCE["steps"], parameterization="pulse",
                        first_level="lower", verbose=False)
    # the problem as it was then: no fibre-length rows, no |F_h(t_f)| terminal constraint, no
    # toe row
    monkeypatch.setattr(limits, "FRICTION_MARGIN", 0.02)  # and its 2 % friction margin
    cmj = C.build_problem(m, fibre_lengths=False, liftoff_fore_aft=False, toe=False)
    r = evaluate_gradient(cmj.with_horizon(float(z[-1])).problem, meth, z)
    assert r["ok"]
    J, gJ = -r["J"], -r["dJ"]  # the problem minimises -J
    assert J == pytest.approx(case["J"], rel=1e-10)
    ref = np.asarray(case["gJ"], float)
    assert np.linalg.norm(gJ - ref) <= 1e-10 * np.linalg.norm(ref)
    P, gP = r["c"][0] + C.PATH_EPSILON, r["dc"][0]
    assert P == pytest.approx(case["P"], rel=1e-10)
    refP = np.asarray(case["gP"], float)
    assert np.linalg.norm(gP - refP) <= 5e-8 * np.linalg.norm(refP)
