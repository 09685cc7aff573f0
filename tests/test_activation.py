"""Oracle tests of the activation dynamics, Eqs. 31 and 32 (assets/README.md §4, §7, §8e)."""

from __future__ import annotations

import dataclasses
import json
import math
import os
from pathlib import Path

import casadi as ca
import numpy as np
import pytest

from musclesim.model.activation import (
    ActivationDynamics,
    eq31_excitation_for_activation,
    eq31_rate,
    eq31_steady_state,
    eq32_rate,
    eq32_steady_state,
    excitation_for_activation,
)
from musclesim.model.backend import CA

REFERENCE = Path(os.environ.get("MUSCLESIM_REFERENCE", "/work/shared/reference"))

# assets/README.md §8e (= default-model.json oracles.muscle_curves), 8 significant figures
A_SS_EQ32 = {
    0.0: 0.02, 0.02: 0.036949153, 0.05: 0.063793103, 0.1: 0.11052632, 0.25: 0.25615385,
    0.5: 0.50363636, 0.75: 0.75258065, 1.0: 1.002,
}  # fmt: skip
# Eq. 32 rates, printed to 0.1 1/s; keys (a, u)
RATE_EQ32 = {
    (0.02, 1.0): 49.1, (0.5, 1.0): 25.1, (1.0, 0.0): -4.9, (0.5, 0.0): -2.4, (0.3, 0.6): 9.7,
    (0.05, 0.05): 0.1,
}  # fmt: skip
U_HOLDING_A_0P05 = 0.0347665  # standing_initial_state.excitation_holding_a_0p05 (§7: 0.03477)


def test_eq32_steady_state_table():
    u = np.array(list(A_SS_EQ32))
    got = eq32_steady_state(u)
    for g, printed in zip(got, A_SS_EQ32.values(), strict=True):
        half_unit = 0.5 * 10.0 ** (math.floor(math.log10(printed)) - 7)
        assert abs(g - printed) <= half_unit * (1 + 1e-9)
    # the rate of Eq. 32 vanishes there (not self-agreement: eq32_rate is the equation itself)
    assert np.allclose(eq32_rate(got, u), 0.0, atol=1e-12)


def test_eq32_rate_table():
    a = np.array([k[0] for k in RATE_EQ32])
    u = np.array([k[1] for k in RATE_EQ32])
    got = eq32_rate(a, u)
    printed = np.array(list(RATE_EQ32.values()))
    assert np.all(np.abs(got - printed) <= 0.05)
    # by hand, e.g. (0.3, 0.6): 0.3*0.6/0.02 + (0.6 - 0.28 - 0.18)/0.2 = 9 + 0.7; all exact
    assert np.allclose(got, printed, rtol=0, atol=1e-12)


def test_eq31_rate_by_hand():
    # (1 - a) u / 0.02 + (0.02 - a)(1 - u) / 0.2
    cases = {(0.02, 1.0): 49.0, (0.5, 1.0): 25.0, (1.0, 0.0): -4.9, (0.5, 0.0): -2.4,
             (0.3, 0.6): 21.0 - 0.56, (0.02, 0.0): 0.0}  # fmt: skip
    for (a, u), expected in cases.items():
        assert eq31_rate(a, u) == pytest.approx(expected, abs=1e-12)
    # Eq. 31 and Eq. 32 agree at u = 0 and u = 1 (bang-bang) up to the a_min term at u = 1
    a = np.linspace(0.02, 1.0, 11)
    assert np.allclose(eq31_rate(a, 0.0), eq32_rate(a, 0.0), atol=1e-12)
    assert np.allclose(eq32_rate(a, 1.0) - eq31_rate(a, 1.0), 0.02 / 0.2, atol=1e-12)


def test_eq31_steady_state():
    u = np.linspace(0.0, 1.0, 41)
    a = eq31_steady_state(u)
    assert np.allclose(eq31_rate(a, u), 0.0, atol=1e-12)
    # a_ss = a_min + (1 - a_min) u / (u + (1 - u) tau_rise / tau_fall), derived from rate = 0
    assert np.allclose(a, 0.02 + 0.98 * u / (u + (1 - u) * 0.1), rtol=1e-14)
    assert a[0] == pytest.approx(0.02) and a[-1] == pytest.approx(1.0)
    assert eq31_steady_state(0.5) == pytest.approx(0.1002 / 0.11, rel=1e-14)


def test_eq32_exceeds_one_and_is_not_clipped():
    assert eq32_steady_state(1.0) == pytest.approx(1.0 + 0.02 * 0.02 / 0.2, rel=1e-15)
    assert eq32_rate(1.0, 1.0) == pytest.approx(0.1, rel=1e-12)  # still rising at a = 1
    dyn = ActivationDynamics("eq32")
    from scipy.integrate import solve_ivp

    sol = solve_ivp(lambda t, a: dyn.rate(a, 1.0), (0.0, 3.0), [0.02], rtol=1e-10, atol=1e-12)
    assert sol.y[0, -1] == pytest.approx(1.002, abs=1e-8)


def test_excitation_for_activation():
    assert excitation_for_activation(0.05) == pytest.approx(U_HOLDING_A_0P05, abs=5e-8)
    assert float(excitation_for_activation(0.05)) == pytest.approx(0.03477, abs=5e-6)
    assert excitation_for_activation(0.02) == pytest.approx(0.0, abs=1e-15)
    assert excitation_for_activation(1.002) == pytest.approx(1.0, abs=1e-12)
    u = np.linspace(0.0, 1.0, 101)
    assert np.allclose(excitation_for_activation(eq32_steady_state(u)), u, atol=1e-12)
    for bad in (0.01, 1.01):
        with pytest.raises(ValueError, match="cannot be held"):
            excitation_for_activation(bad)
    # equal time constants: Eq. 32's steady state is u + a_min, the inverse a - a_min
    assert excitation_for_activation(0.5, tau_rise=0.1, tau_fall=0.1) == pytest.approx(0.48)


def test_eq31_excitation_for_activation():
    u = np.linspace(0.0, 1.0, 101)
    assert np.allclose(eq31_excitation_for_activation(eq31_steady_state(u)), u, atol=1e-12)
    with pytest.raises(ValueError):
        eq31_excitation_for_activation(1.001)


def test_activation_dynamics_dataclass():
    d32, d31 = ActivationDynamics("eq32"), ActivationDynamics("eq31")
    assert (d32.tau_rise, d32.tau_fall, d32.a_min) == (0.02, 0.2, 0.02)
    assert d32.rate(0.3, 0.6) == pytest.approx(9.7, abs=1e-12)
    assert d31.rate(0.3, 0.6) == pytest.approx(20.44, abs=1e-12)
    assert d32.steady_state(0.05) == pytest.approx(A_SS_EQ32[0.05], abs=5e-10)
    assert d31.steady_state(1.0) == pytest.approx(1.0)
    assert d32.excitation_for(0.05) == pytest.approx(U_HOLDING_A_0P05, abs=5e-8)
    assert d31.excitation_for(d31.steady_state(0.3)) == pytest.approx(0.3)
    slow = ActivationDynamics("eq32", tau_rise=0.04, tau_fall=0.4, a_min=0.01)
    assert slow.rate(0.3, 0.6) == pytest.approx(0.3 * 0.6 / 0.04 + (0.6 - 0.29 - 0.18) / 0.4)
    with pytest.raises(dataclasses.FrozenInstanceError):
        d32.tau_rise = 0.01  # type: ignore[misc]


@pytest.mark.parametrize(
    "kwargs",
    [
        {"equation": "eq33"},
        {"equation": "eq32", "tau_rise": 0.0},
        {"equation": "eq32", "tau_fall": -0.2},
        {"equation": "eq31", "a_min": 1.0},
        {"equation": "eq31", "a_min": -0.01},
    ],
)
def test_activation_dynamics_validation(kwargs):
    with pytest.raises(ValueError):
        ActivationDynamics(**kwargs)


@pytest.mark.parametrize("equation", ["eq31", "eq32"])
def test_casadi_backend_matches_numpy(equation):
    dyn = ActivationDynamics(equation)
    a_s, u_s = ca.SX.sym("a", 6, 1), ca.SX.sym("u", 6, 1)
    fn = ca.Function("da", [a_s, u_s], [dyn.rate(a_s, u_s, xp=CA), dyn.steady_state(u_s)])
    a = np.array([k[0] for k in RATE_EQ32])
    u = np.array([k[1] for k in RATE_EQ32])
    rate, ss = (np.array(x).ravel() for x in fn(a, u))
    assert np.allclose(rate, dyn.rate(a, u), rtol=1e-12, atol=1e-14)
    assert np.allclose(ss, dyn.steady_state(u), rtol=1e-12, atol=1e-14)


def test_embedded_oracles_match_reference_json():
    path = REFERENCE / "default-model.json"
    if not path.exists():
        pytest.skip(f"reference data set not available at {path}")
    ref = json.loads(path.read_text())
    mc = ref["oracles"]["muscle_curves"]
    assert {float(k): v for k, v in mc["activation_steady_state"].items()} == A_SS_EQ32
    rates = {}
    for key, value in mc["activation_rate"].items():
        a, u = (float(part.split("=")[1]) for part in key.split(","))
        rates[(a, u)] = value
    assert rates == RATE_EQ32
    assert ref["standing_initial_state"]["excitation_holding_a_0p05"] == U_HOLDING_A_0P05
    act = ref["muscle_model"]["activation"]
    d = ActivationDynamics("eq32")
    assert (act["tau_rise"], act["tau_fall"], act["a_min"]) == (d.tau_rise, d.tau_fall, d.a_min)
