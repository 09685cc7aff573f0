"""Oracle tests of the muscle curves (assets/README.md §8e, default-model.json
``oracles.muscle_curves``).

The oracle tables are copied here (printed to 8 significant figures) because the reference
directory is not part of the repository; ``test_embedded_tables_match_reference_json`` checks
the copy against the JSON when it is available.
"""

from __future__ import annotations

import json
import math
import os
from pathlib import Path

import casadi as ca
import numpy as np
import pytest

from musclesim.model import curves
from musclesim.model.backend import CA

REFERENCE = Path(os.environ.get("MUSCLESIM_REFERENCE", "/work/shared/reference"))

# assets/README.md §8e (= default-model.json oracles.muscle_curves), 8 significant figures
F_ACTIVE = {
    0.4: 0.025568448, 0.5: 0.053754354, 0.6: 0.29977118, 0.7: 0.68257794, 0.8: 0.83484291,
    0.9: 0.93580526, 1.0: 0.99933348, 1.1: 0.952581, 1.2: 0.79252204, 1.3: 0.57935379,
    1.4: 0.37816367, 1.5: 0.22429892, 1.6: 0.12287955,
}  # fmt: skip
F_PASSIVE = {
    0.9: 0.0, 1.0: 0.0, 1.1: 0.017682216, 1.2: 0.052122469, 1.3: 0.11920292, 1.4: 0.2498578,
    1.5: 0.50433877, 1.6: 1.0,
}  # fmt: skip
F_VELOCITY = {
    -1.0: 0.0, -0.75: 0.096484189, -0.5: 0.23403639, -0.25: 0.47082649, -0.1: 0.74517159,
    0.0: 1.0, 0.1: 1.2065087, 0.25: 1.4007658, 0.5: 1.5884234, 0.75: 1.7074138, 1.0: 1.794343,
}  # fmt: skip
F_VELOCITY_INVERSE = {
    0.0: -1.0, 0.25: -0.47716828, 0.5: -0.22917785, 1.0: 0.0, 1.25: 0.12723764,
    1.5: 0.36480921, 1.75: 0.86411407,
}  # fmt: skip
F_ACTIVE_PEAK = (1.01361, 1.0004655)  # (l, value), JSON oracles.muscle_curves.f_active_peak


def assert_printed(value: float, printed: float, sig: int = 8, zero_atol: float = 1e-12) -> None:
    """|value - printed| within half a unit of the last printed significant digit."""
    if printed == 0.0:
        assert abs(value) <= zero_atol, (value, printed)
        return
    half_unit = 0.5 * 10.0 ** (math.floor(math.log10(abs(printed))) - sig + 1)
    assert abs(value - printed) <= half_unit * (1 + 1e-9), (value, printed, half_unit)


@pytest.mark.parametrize(
    ("fn", "table"),
    [
        (curves.active_force_length, F_ACTIVE),
        (curves.passive_force_length, F_PASSIVE),
        (curves.force_velocity, F_VELOCITY),
        (curves.force_velocity_inverse, F_VELOCITY_INVERSE),
    ],
    ids=["f_L", "f_PE", "f_V", "f_V_inverse"],
)
def test_curve_tables(fn, table):
    x = np.array(list(table))
    y = fn(x)  # vectorised call
    for xi, yi, printed in zip(x, y, table.values(), strict=True):
        assert_printed(float(yi), printed)
        assert float(fn(float(xi))) == pytest.approx(float(yi), rel=1e-15, abs=1e-300)


def test_force_velocity_anchor_points():
    assert curves.force_velocity(0.0) == pytest.approx(1.0, abs=1e-15)
    assert curves.force_velocity(-1.0) == pytest.approx(0.0, abs=1e-15)
    assert curves.force_velocity_inverse(1.0) == pytest.approx(0.0, abs=1e-15)
    assert curves.force_velocity_inverse(0.0) == pytest.approx(-1.0, abs=1e-15)
    # d1, d4 are the values re-solved for these anchors (not the printed -0.318, 0.886)
    d1 = 1.0 / (math.asinh(curves.D3) - math.asinh(curves.D3 - curves.D2))
    assert curves.D1 == pytest.approx(d1, rel=1e-14)
    assert curves.D4 == pytest.approx(1.0 - d1 * math.asinh(curves.D3), rel=1e-14)


def test_force_velocity_inverse_round_trip():
    v = np.linspace(-3.0, 3.0, 601)
    assert np.allclose(curves.force_velocity_inverse(curves.force_velocity(v)), v, atol=1e-12)
    f = np.linspace(-0.5, 2.0, 251)  # includes f_V < 0 (v < -1, slack tendon case)
    assert np.allclose(curves.force_velocity(curves.force_velocity_inverse(f)), f, atol=1e-12)
    assert np.all(curves.force_velocity_inverse(np.array([-0.1, -0.5])) < -1.0)


def test_active_force_length_peak():
    from scipy.optimize import minimize_scalar

    res = minimize_scalar(
        lambda x: -curves.active_force_length(x), bracket=(0.95, 1.0, 1.1), tol=1e-12
    )
    assert res.x == pytest.approx(F_ACTIVE_PEAK[0], abs=5e-6)
    assert -res.fun == pytest.approx(F_ACTIVE_PEAK[1], abs=5e-8)
    assert res.x == pytest.approx(curves.FL_PEAK_LENGTH, abs=5e-5)
    assert -res.fun == pytest.approx(curves.FL_PEAK_VALUE, abs=5e-6)
    # not renormalised: f_L(1) < 1
    assert curves.active_force_length(1.0) < 1.0


def test_passive_is_zero_at_and_below_slack():
    l = np.linspace(0.0, 1.0, 101)
    assert np.all(curves.passive_force_length(l) == 0.0)
    assert np.all(curves.passive_force_length_derivative(l) == 0.0)
    assert curves.passive_force_length(1.0 + 1e-6) > 0.0
    assert curves.passive_force_length(1.0 + curves.E0) == pytest.approx(1.0, rel=1e-14)


def test_active_force_length_at_vanishing_width():
    # Second Gaussian term's width b32 + b42 l is exactly 0.0 at l = 0.15 in floating point:
    # finite values, no division by zero (underflow of exp to 0 is expected).
    assert curves.FL_TERMS[1][2] + curves.FL_TERMS[1][3] * 0.15 == 0.0
    with np.errstate(divide="raise", invalid="raise", over="raise", under="ignore"):
        value = curves.active_force_length(np.array([0.15]))
        slope = curves.active_force_length_derivative(np.array([0.15]))
    assert np.all(np.isfinite(value)) and np.all(np.isfinite(slope))
    # the second term contributes exactly 0 there; the first and third are ordinary
    first = 0.815 * math.exp(-0.5 * (0.15 - 1.055) ** 2 / (0.162 + 0.063 * 0.15) ** 2)
    third = 0.1 * math.exp(-0.5 * (0.15 - 1.0) ** 2 / 0.354**2)
    assert value[0] == pytest.approx(first + third, rel=1e-12)


@pytest.mark.parametrize(
    ("fn", "dfn", "x"),
    [
        (curves.active_force_length, curves.active_force_length_derivative,
         np.linspace(0.2, 1.9, 35)),
        (curves.passive_force_length, curves.passive_force_length_derivative,
         np.linspace(1.005, 1.9, 30)),
        (curves.force_velocity, curves.force_velocity_derivative, np.linspace(-1.5, 1.5, 31)),
        (curves.force_velocity_inverse, curves.force_velocity_inverse_derivative,
         np.linspace(-0.3, 1.8, 22)),
    ],
    ids=["f_L", "f_PE", "f_V", "f_V_inverse"],
)  # fmt: skip
def test_derivatives_match_central_differences(fn, dfn, x):
    h = 1e-6
    fd = (fn(x + h) - fn(x - h)) / (2 * h)
    assert np.allclose(dfn(x), fd, rtol=1e-7, atol=1e-7)


@pytest.mark.parametrize(
    ("fn", "x"),
    [
        (curves.active_force_length, np.array([0.15, 0.4, 0.7, 1.0, 1.3, 1.6])),
        (curves.active_force_length_derivative, np.array([0.3, 0.7, 1.0, 1.3, 1.6, 1.9])),
        (curves.passive_force_length, np.array([0.5, 1.0, 1.1, 1.3, 1.6, 1.8])),
        (curves.passive_force_length_derivative, np.array([0.5, 1.0, 1.1, 1.3, 1.6, 1.8])),
        (curves.force_velocity, np.array([-1.2, -1.0, -0.3, 0.0, 0.4, 1.0])),
        (curves.force_velocity_derivative, np.array([-1.2, -1.0, -0.3, 0.0, 0.4, 1.0])),
        (curves.force_velocity_inverse, np.array([-0.2, 0.0, 0.3, 1.0, 1.4, 1.75])),
        (curves.force_velocity_inverse_derivative, np.array([-0.2, 0.0, 0.3, 1.0, 1.4, 1.75])),
    ],
)
def test_casadi_backend_matches_numpy(fn, x):
    sym = ca.SX.sym("x", x.size, 1)
    f = ca.Function("f", [sym], [fn(sym, xp=CA)])
    got = np.array(f(x)).ravel()
    assert np.allclose(got, fn(x), rtol=1e-12, atol=1e-14)


def test_embedded_tables_match_reference_json():
    path = REFERENCE / "default-model.json"
    if not path.exists():
        pytest.skip(f"reference data set not available at {path}")
    ref = json.loads(path.read_text())
    mc = ref["oracles"]["muscle_curves"]
    for key, table in [
        ("f_active", F_ACTIVE),
        ("f_passive", F_PASSIVE),
        ("f_velocity", F_VELOCITY),
        ("f_velocity_inverse", F_VELOCITY_INVERSE),
    ]:
        assert {float(k): v for k, v in mc[key].items()} == pytest.approx(table, abs=1e-15)
    assert (mc["f_active_peak"]["l"], mc["f_active_peak"]["value"]) == F_ACTIVE_PEAK
    fv = ref["muscle_model"]["force_velocity"]
    assert (fv["d1"], fv["d2"], fv["d3"], fv["d4"]) == (curves.D1, curves.D2, curves.D3, curves.D4)
    fl = ref["muscle_model"]["active_force_length"]
    assert (tuple(fl["b1"]), tuple(fl["b2"]), tuple(fl["b3"])) == curves.FL_TERMS
    pe = ref["muscle_model"]["passive"]
    assert (pe["kPE"], pe["e0"]) == (curves.KPE, curves.E0)
