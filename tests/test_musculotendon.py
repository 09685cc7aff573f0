"""Oracle tests of the musculotendon model, Eq. 30 (assets/README.md §3, §4, §7, §8e).

Oracle values are copied from default-model.json (the reference directory is not part of the
repository); ``test_embedded_oracles_match_reference_json`` checks the copy when it is there.
"""

from __future__ import annotations

import dataclasses
import json
import os
from pathlib import Path

import casadi as ca
import numpy as np
import pytest

from musclesim.errors import EquilibriumError
from musclesim.model import curves
from musclesim.model.backend import CA
from musclesim.model.musculotendon import (
    FIBRE_PROJECTION_FLOOR,
    MuscleParameters,
    fibre_guard_active,
    fibre_state,
    isometric_activation,
    isometric_tendon_force,
    tendon_force_rate,
    tendon_force_rate_dF,
)

REFERENCE = Path(os.environ.get("MUSCLESIM_REFERENCE", "/work/shared/reference"))

# default-model.json "muscles" (final F0 set): name, F0 [N], lM0 [m], lTs [m], alpha0 [deg]
MUSCLES = [
    ("SOL", 6219.0, 0.05083, 0.25413, 25.0),
    ("GAS", 3027.0, 0.061, 0.38796, 17.0),
    ("OPF", 4358.0, 0.03152, 0.31394, 12.0),
    ("TA", 3000.0, 0.09963, 0.22469, 5.0),
    ("VAS", 6171.0, 0.08845, 0.14789, 3.0),
    ("RF", 1443.0, 0.1159, 0.32107, 5.0),
    ("HAMS", 3634.0, 0.11082, 0.32832, 0.0),
    ("GMAX", 2616.0, 0.14945, 0.11601, 0.0),
]
# assets/README.md §3 printed columns: w [m] (5 decimals), kT [N/m] (4 significant figures)
WIDTH_KT = {
    "SOL": (0.02148, 7.416e05), "GAS": (0.01783, 2.364e05), "OPF": (0.00655, 4.207e05),
    "TA": (0.00868, 4.046e05), "VAS": (0.00463, 1.264e06), "RF": (0.01010, 1.362e05),
    "HAMS": (0.0, 3.354e05), "GMAX": (0.0, 6.833e05),
}  # fmt: skip

# default-model.json standing_initial_state.muscles: a, FT [N], lMT [m], lM [m], lM/lM0, cos
STANDING = {
    "SOL": (0.05, 349.415301, 0.3049026926, 0.0546964764, 1.07606682, 0.919648049),
    "GAS": (0.0616733303, 211.130423, 0.4520217468, 0.0656381698, 1.07603557, 0.962378629),
    "OPF": (0.05, 367.181025, 0.3514985128, 0.0372663727, 1.18230878, 0.984416567),
    "TA": (0.05, 112.226179, 0.2976533991, 0.0732028548, 0.734747112, 0.992939718),
    "VAS": (0.05, 210.743719, 0.2098821252, 0.0619985152, 0.700944208, 0.997208678),
    "RF": (0.0662739853, 91.5049186, 0.4288314641, 0.10756494, 0.928084037, 0.995580755),
    "HAMS": (0.0478440361, 164.075267, 0.4294736176, 0.100664437, 0.908359833, 1.0),
    "GMAX": (0.05, 72.7428846, 0.2146982285, 0.0985817744, 0.659630475, 1.0),
}
UNIAXIAL = ("SOL", "OPF", "TA", "VAS", "GMAX")
# default-model.json standing_initial_state.tendon_state_eigen_per_s (4 significant figures)
TENDON_EIGEN = {
    "SOL": -614.8, "GAS": -360.1, "OPF": -342.6, "TA": -1487.0, "VAS": -2189.0,
    "RF": -710.7, "HAMS": -929.0, "GMAX": -5767.0,
}  # fmt: skip

# default-model.json oracles.eq30_spot_checks (per leg)
SPOT_KEYS = ("lMT", "a", "F_iso", "FT", "vMT", "lT", "lM", "cos_alpha", "fV_required", "vM",
             "dFT_dt")  # fmt: skip
SPOT = {
    "SOL": (0.3049026926, 0.5, 2840.33204, 3124.36524, -0.2, 0.258343191, 0.0512762134,
            0.908013654, 1.10396604, 0.0231718758, -167237.783),
    "VAS": (0.2594759407, 1.0, 5041.16475, 4032.9318, -0.5, 0.151079467, 0.108495273,
            0.99908937, 0.797175914, -0.069785143, -543906.173),
    "GAS": (0.4493759167, 0.2, 583.260799, 583.260799, 0.1, 0.390426898, 0.0615878426,
            0.957153487, 1.0, 0.0, 23643.4871),
    "HAMS": (0.4429440229, 0.3, 1092.47099, 1310.96519, 0.0, 0.332228567, 0.110715456, 1.0,
             1.20349556, 0.108844809, -36507.4389),
}  # fmt: skip


@pytest.fixture(scope="module")
def p() -> MuscleParameters:
    names, F0, lM0, lTs, alpha_deg = zip(*MUSCLES, strict=True)
    return MuscleParameters(
        names=names,
        F0=np.array(F0),
        lM0=np.array(lM0),
        lTs=np.array(lTs),
        alpha0=np.deg2rad(alpha_deg),
        vmax=np.full(8, 10.0),
        tendon_strain=np.full(8, 0.033),
    )


def _standing(p, column):
    return np.array([STANDING[n][column] for n in p.names])


def _spot_state(p, name):
    """Standing state for all muscles, with muscle ``name`` set to its spot-check row."""
    row = dict(zip(SPOT_KEYS, SPOT[name], strict=True))
    i = p.index(name)
    F, l_mt, a = _standing(p, 1), _standing(p, 2), _standing(p, 0)
    v = np.zeros(p.n)
    F[i], l_mt[i], a[i], v[i] = row["FT"], row["lMT"], row["a"], row["vMT"]
    return i, row, F, l_mt, v, a


# --- parameters ----------------------------------------------------------------------------
def test_derived_parameters_match_table(p):
    for i, name in enumerate(p.names):
        w, kT = WIDTH_KT[name]
        assert p.width[i] == pytest.approx(w, abs=5e-6)
        assert p.kT[i] == pytest.approx(kT, rel=1e-3)
    assert p.n == 8
    assert p.width[p.index("GMAX")] == 0.0


def test_with_F0_scales_stiffness_and_leaves_original(p):
    q = p.with_F0(2.0 * p.F0)
    assert isinstance(q, MuscleParameters) and q is not p
    assert np.allclose(q.kT, 2.0 * p.kT, rtol=1e-15)
    assert np.array_equal(q.lM0, p.lM0) and q.names == p.names
    assert p.F0[0] == 6219.0
    with pytest.raises(dataclasses.FrozenInstanceError):
        p.F0 = q.F0  # type: ignore[misc]
    with pytest.raises(ValueError, match="read-only"):
        p.F0[0] = 1.0


@pytest.mark.parametrize(
    ("field", "value", "message"),
    [
        ("F0", -1.0, "muscle 'GAS': F0"),
        ("lTs", 0.0, "muscle 'GAS': lTs"),
        ("alpha0", np.pi / 2, "muscle 'GAS': alpha0"),
        ("vmax", np.nan, "muscle 'GAS': vmax"),
    ],
)
def test_parameter_validation_names_the_muscle(p, field, value, message):
    arr = np.array(getattr(p, field))
    arr[1] = value
    with pytest.raises(ValueError, match=message):
        dataclasses.replace(p, **{field: arr})


def test_parameter_shape_validation(p):
    with pytest.raises(ValueError, match="shape"):
        dataclasses.replace(p, lM0=p.lM0[:7])


# --- Eq. 30 spot checks --------------------------------------------------------------------
@pytest.mark.parametrize("name", list(SPOT))
def test_eq30_spot_checks(p, name):
    i, row, F, l_mt, v, a = _spot_state(p, name)
    rel = 1e-6
    F_iso = isometric_tendon_force(l_mt, a, p)
    assert F_iso[i] == pytest.approx(row["F_iso"], rel=rel)
    l_T, l_M, cos_alpha, l_norm = fibre_state(F, l_mt, p)
    assert l_T[i] == pytest.approx(row["lT"], rel=rel)
    assert l_M[i] == pytest.approx(row["lM"], rel=rel)
    assert cos_alpha[i] == pytest.approx(row["cos_alpha"], rel=rel)
    # required f_V and vM from the chain of §4, computed from the curves module
    fv = (F[i] / (p.F0[i] * cos_alpha[i]) - curves.passive_force_length(l_norm[i])) / (
        a[i] * curves.active_force_length(l_norm[i])
    )
    assert fv == pytest.approx(row["fV_required"], rel=rel)
    vM = curves.force_velocity_inverse(fv) * p.vmax[i] * p.lM0[i]
    assert vM == pytest.approx(row["vM"], rel=rel, abs=1e-9)
    rate = tendon_force_rate(F, l_mt, v, a, p)
    assert rate[i] == pytest.approx(row["dFT_dt"], rel=rel)
    assert not fibre_guard_active(F, l_mt, p).any()


# --- standing initial state (assets/README.md §7) -------------------------------------------
def test_standing_uniaxial_isometric_forces(p):
    F = isometric_tendon_force(_standing(p, 2), _standing(p, 0), p)
    for name in UNIAXIAL:
        i = p.index(name)
        assert F[i] == pytest.approx(STANDING[name][1], rel=1e-6)


def test_standing_fibre_state_and_activations(p):
    F, l_mt = _standing(p, 1), _standing(p, 2)
    _, l_M, cos_alpha, l_norm = fibre_state(F, l_mt, p)
    assert np.allclose(l_M, _standing(p, 3), rtol=1e-6)
    assert np.allclose(l_norm, _standing(p, 4), rtol=1e-6)
    assert np.allclose(cos_alpha, _standing(p, 5), rtol=1e-6)
    a = isometric_activation(F, l_mt, p)
    assert np.allclose(a, _standing(p, 0), rtol=1e-6)
    assert not fibre_guard_active(F, l_mt, p).any()


def test_isometric_force_is_an_equilibrium_of_eq30(p):
    l_mt, a = _standing(p, 2), _standing(p, 0)
    F = isometric_tendon_force(l_mt, a, p)
    _, _, cos_alpha, l_norm = fibre_state(F, l_mt, p)
    residual = (
        F
        - p.F0
        * (a * curves.active_force_length(l_norm) + curves.passive_force_length(l_norm))
        * cos_alpha
    )
    assert np.all(np.abs(residual) <= 1e-10 * p.F0)
    assert np.all(np.abs(tendon_force_rate(F, l_mt, np.zeros(p.n), a, p)) < 1e-4)


def test_isometric_force_against_bracketing_root_finder(p):
    """Independent scalar brentq on the §4 equation over a length sweep at a = 1 and a = 0."""
    from scipy.optimize import brentq

    def residual(F, i, l_mt, a):
        x = l_mt - p.lTs[i] - F / p.kT[i]
        l_m = np.hypot(x, p.lM0[i] * np.sin(p.alpha0[i]))
        ln = l_m / p.lM0[i]
        f_l = sum(
            b1 * np.exp(-0.5 * (ln - b2) ** 2 / (b3 + b4 * ln) ** 2)
            for b1, b2, b3, b4 in curves.FL_TERMS
        )
        f_pe = (np.exp(4.0 * (ln - 1.0) / 0.6) - 1.0) / (np.exp(4.0) - 1.0) if ln > 1 else 0.0
        return F - p.F0[i] * (a * f_l + f_pe) * x / l_m

    for a in (1.0, 0.3, 0.0):
        for s in np.linspace(0.55, 1.6, 8):  # zero-force fibre lengths s lM0
            l_mt = p.lTs + np.sqrt(np.maximum((s * p.lM0) ** 2 - p.width**2, 0.0)) + 1e-3
            F = isometric_tendon_force(l_mt, np.full(p.n, a), p)
            for i in range(p.n):
                hi = p.kT[i] * (l_mt[i] - p.lTs[i]) * (1 - 1e-9)
                if residual(0.0, i, l_mt[i], a) >= 0.0:
                    expected = 0.0
                else:
                    expected = brentq(residual, 0.0, hi, args=(i, l_mt[i], a), xtol=1e-12)
                assert F[i] == pytest.approx(expected, rel=1e-9, abs=1e-8), (a, s, p.names[i])


def test_isometric_force_slack_and_passive_cases(p):
    a1 = np.ones(p.n)
    assert np.all(isometric_tendon_force(p.lTs - 0.01, a1, p) == 0.0)
    assert np.all(isometric_tendon_force(p.lTs, a1, p) == 0.0)
    # passive (a = 0), fibre shorter than optimal at zero force: no force
    l_short = p.lTs + 0.9 * p.lM0 * np.cos(p.alpha0)
    assert np.all(isometric_tendon_force(l_short, np.zeros(p.n), p) == 0.0)
    # passive, stretched: F = F0 f_PE cos(alpha) at the solved fibre state
    l_long = p.lTs + 1.4 * p.lM0
    F = isometric_tendon_force(l_long, np.zeros(p.n), p)
    _, _, cos_alpha, l_norm = fibre_state(F, l_long, p)
    assert np.all(F > 0.0)
    assert np.allclose(F, p.F0 * curves.passive_force_length(l_norm) * cos_alpha, rtol=1e-10)
    # passive force is below the active one at the same length
    assert np.all(F < isometric_tendon_force(l_long, a1, p))


def test_isometric_force_without_root_raises(p):
    l_mt = _standing(p, 2)
    l_mt[p.index("VAS")] = p.lTs[p.index("VAS")] + 1e-7  # tendon barely taut, guard active
    with pytest.raises(EquilibriumError, match="VAS"):
        isometric_tendon_force(l_mt, np.ones(p.n), p)


# --- slack tendon and fibre guard ------------------------------------------------------------
def test_slack_tendon_holds_zero_force(p):
    l_mt, a = _standing(p, 2), np.full(p.n, 0.5)
    v_fast = np.full(p.n, -3.0)  # faster than vmax lM0 (<= 1.5 m/s) for every muscle
    zero = np.zeros(p.n)
    # the unclipped chain at F_T = 0 would drive the force negative
    _, _, cos_alpha, l_norm = fibre_state(zero, l_mt, p)
    fv = -curves.passive_force_length(l_norm) / (a * curves.active_force_length(l_norm))
    chain = p.kT * (v_fast - curves.force_velocity_inverse(fv) * p.vmax * p.lM0 / cos_alpha)
    assert np.all(chain < 0.0)
    assert np.all(tendon_force_rate(zero, l_mt, v_fast, a, p) == 0.0)
    assert np.all(tendon_force_rate(np.full(p.n, -50.0), l_mt, v_fast, a, p) == 0.0)
    assert np.all(tendon_force_rate_dF(zero, l_mt, v_fast, a, p) == 0.0)
    # a taut tendon may lose force; a slack one may regain it (positive rate passes through)
    assert np.all(tendon_force_rate(np.full(p.n, 1.0), l_mt, v_fast, a, p) < 0.0)
    slow = tendon_force_rate(zero, l_mt, np.full(p.n, 0.2), a, p)
    assert np.all(slow > 0.0)
    assert np.allclose(tendon_force_rate(np.full(p.n, -50.0), l_mt, np.full(p.n, 0.2), a, p), slow)


def test_fibre_guard(p):
    l_mt = p.lTs + 0.05 * p.lM0  # projection below the floor at any F_T >= 0
    F = np.full(p.n, 10.0)
    assert fibre_guard_active(F, l_mt, p).all()
    _, l_M, cos_alpha, _ = fibre_state(F, l_mt, p)
    floor = FIBRE_PROJECTION_FLOOR * p.lM0
    assert np.allclose(l_M * cos_alpha, floor, rtol=1e-14)
    assert np.all(cos_alpha > 0.0)
    rate = tendon_force_rate(F, l_mt, np.zeros(p.n), np.full(p.n, 0.5), p)
    assert np.all(np.isfinite(rate))
    # inactive as soon as the projection exceeds the floor
    assert not fibre_guard_active(F, p.lTs + F / p.kT + 1.01 * floor, p).any()


# assets/README.md §4 / JSON oracles.fibre_length_range_cmj_box: shortest zero-force fibre
# length l/lM0 of each muscle over the countermovement-jump box
L_NORM_MIN_CMJ = {
    "SOL": 0.527, "GAS": 0.293, "OPF": 0.995, "TA": 0.578, "VAS": 0.522, "RF": 0.236,
    "HAMS": 0.39, "GMAX": 0.561,
}  # fmt: skip


def test_fibre_guard_over_cmj_box(p):
    """Guard inactive at each muscle's shortest CMJ-box length (zero force), except GAS at
    full plantarflexion with deep knee flexion, whose projection there is 0.018 lM0."""
    l_min = np.array([L_NORM_MIN_CMJ[n] for n in p.names]) * p.lM0
    l_mt = p.lTs + np.sqrt(l_min**2 - p.width**2)
    active = fibre_guard_active(np.zeros(p.n), l_mt, p)
    assert active.tolist() == [n == "GAS" for n in p.names]


# --- stiffness of the tendon state -----------------------------------------------------------
def _central_dF(F, l_mt, v, a, p, h):
    return (tendon_force_rate(F + h, l_mt, v, a, p) - tendon_force_rate(F - h, l_mt, v, a, p)) / (
        2.0 * h
    )


def test_dF_partial_standing_state(p):
    F, l_mt, a, v = _standing(p, 1), _standing(p, 2), _standing(p, 0), np.zeros(p.n)
    d = tendon_force_rate_dF(F, l_mt, v, a, p)
    assert np.allclose(d, _central_dF(F, l_mt, v, a, p, 1e-4), rtol=1e-6)
    oracle = np.array([TENDON_EIGEN[n] for n in p.names])
    # The JSON values lie 0.04-0.2 % beyond the exact partial (GMAX -5767 vs -5755.2); they
    # are reproduced by central differences with a step of 1e-3 F0 (next test).
    assert np.allclose(d, oracle, rtol=2.5e-3)
    assert d[p.index("GMAX")] == pytest.approx(-5755.2, abs=0.1)
    assert np.argmin(d) == p.index("GMAX")


def test_tendon_eigen_oracle_is_a_coarse_central_difference(p):
    F, l_mt, a, v = _standing(p, 1), _standing(p, 2), _standing(p, 0), np.zeros(p.n)
    oracle = np.array([TENDON_EIGEN[n] for n in p.names])
    coarse = _central_dF(F, l_mt, v, a, p, 1e-3 * p.F0)
    assert np.allclose(coarse, oracle, rtol=5e-4)


@pytest.mark.parametrize("name", list(SPOT))
def test_dF_partial_spot_states(p, name):
    _, _, F, l_mt, v, a = _spot_state(p, name)
    d = tendon_force_rate_dF(F, l_mt, v, a, p)
    assert np.allclose(d, _central_dF(F, l_mt, v, a, p, 1e-3), rtol=1e-6)


def test_dF_partial_random_states_and_guard(p):
    rng = np.random.default_rng(7)
    for _ in range(20):
        l_norm0 = rng.uniform(0.6, 1.5, p.n)
        l_mt = p.lTs + np.sqrt((l_norm0 * p.lM0) ** 2 - p.width**2) + rng.uniform(0, 0.01, p.n)
        a = rng.uniform(0.02, 1.0, p.n)
        F = isometric_tendon_force(l_mt, a, p) * rng.uniform(0.5, 1.5, p.n)
        v = rng.uniform(-1.0, 1.0, p.n)
        d = tendon_force_rate_dF(F, l_mt, v, a, p)
        h = 1e-6 * (F + 1.0)
        assert np.allclose(d, _central_dF(F, l_mt, v, a, p, h), rtol=1e-5, atol=1e-6)
    # guard active: the projection is frozen, only pennation-free terms remain
    l_mt = p.lTs + 0.05 * p.lM0
    F, a, v = np.full(p.n, 10.0), np.full(p.n, 0.5), np.zeros(p.n)
    d = tendon_force_rate_dF(F, l_mt, v, a, p)
    assert np.allclose(d, _central_dF(F, l_mt, v, a, p, 1e-3), rtol=1e-6)


# --- casadi twin --------------------------------------------------------------------------------
def test_casadi_backend_matches_numpy(p):
    n = p.n
    F_s, l_s, v_s, a_s = (ca.SX.sym(s, n, 1) for s in ("F", "l", "v", "a"))
    l_T, l_M, cos_alpha, l_norm = fibre_state(F_s, l_s, p, xp=CA)
    rate = tendon_force_rate(F_s, l_s, v_s, a_s, p, xp=CA)
    fn = ca.Function("eq30", [F_s, l_s, v_s, a_s], [l_T, l_M, cos_alpha, l_norm, rate])
    dfn = ca.Function("deq30", [F_s, l_s, v_s, a_s], [ca.diag(ca.jacobian(rate, F_s))])
    states = [_spot_state(p, name)[2:] for name in SPOT]
    F0, l0, a0 = _standing(p, 1), _standing(p, 2), _standing(p, 0)
    states.append((F0, l0, np.zeros(n), a0))
    states.append((np.zeros(n), l0, np.full(n, -3.0), a0))  # slack-tendon branch
    states.append((np.full(n, 10.0), p.lTs + 0.05 * p.lM0, np.zeros(n), a0))  # fibre guard
    for F, l_mt, v, a in states:
        got = [np.array(x).ravel() for x in fn(F, l_mt, v, a)]
        want = [*fibre_state(F, l_mt, p), tendon_force_rate(F, l_mt, v, a, p)]
        for g, w in zip(got, want, strict=True):
            assert np.allclose(g, w, rtol=1e-12, atol=1e-9)
        if np.any(F <= 0.0):
            continue  # max(F_T, 0) has a kink at 0, where casadi picks its own subgradient
        d = np.array(dfn(F, l_mt, v, a)).ravel()
        assert np.allclose(d, tendon_force_rate_dF(F, l_mt, v, a, p), rtol=1e-9, atol=1e-9)


def test_embedded_oracles_match_reference_json(p):
    path = REFERENCE / "default-model.json"
    if not path.exists():
        pytest.skip(f"reference data set not available at {path}")
    ref = json.loads(path.read_text())
    rows = {m["name"]: m for m in ref["muscles"]}
    for name, F0, lM0, lTs, alpha in MUSCLES:
        m = rows[name]
        assert (m["F0"], m["lM0"], m["lTs"], m["alpha0_deg"]) == (F0, lM0, lTs, alpha)
    st = ref["standing_initial_state"]
    for name, (a, F, l_mt, l_m, l_norm, cos_alpha) in STANDING.items():
        m = st["muscles"][name]
        got = (m["a"], m["FT"], m["lMT"], m["lM"], m["lM_norm"], m["cos_alpha"])
        assert got == (a, F, l_mt, l_m, l_norm, cos_alpha)
        assert m["uniaxial"] == (name in UNIAXIAL)
    assert st["tendon_state_eigen_per_s"] == TENDON_EIGEN
    for row in ref["oracles"]["eq30_spot_checks"]:
        assert tuple(row[k] for k in SPOT_KEYS) == SPOT[row["muscle"]]
    mm = ref["muscle_model"]
    assert mm["tendon"]["strain_at_F0"] == 0.033
    assert mm["force_velocity"]["vmax_lM0_per_s"] == 10.0
