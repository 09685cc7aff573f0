"""The named muscle curve sets (:mod:`musclesim.model.curve_sets`) against OpenSim 4.6 itself.

OpenSim runs in a child process (the ``opensim`` and ``casadi`` wheels cannot share one; see
:mod:`musclesim.exchange.opensim_oracle`), which evaluates each class's own curves at ~30 points
per curve:

- Millard2012EquilibriumMuscle: the curve objects of a default muscle
  (``get_ActiveForceLengthCurve().calcValue`` etc.), and a ForceVelocityInverseCurve with the
  ForceVelocityCurve of the same (0.1 end-slope) shape;
- DeGrooteFregly2016Muscle: its ``calc*Multiplier`` methods and ``calcForceVelocityInverseCurve``;
- Thelen2003Muscle (no curve objects exposed): a one-muscle model (ground -> slider body, no
  pennation) whose fibre length and activation are set in a state; after realizing to Dynamics
  the muscle's ``getActiveForceLengthMultiplier``, ``getPassiveForceMultiplier``,
  ``getTendonForce``/F0 at ``getTendonLength``/lTs, and the pair ``getNormalizedFiberVelocity``,
  ``getForceVelocityMultiplier``. Thelen2003Muscle computes that pair by solving the
  equilibrium for f_V = (f_T/cos(alpha) - f_PE)/(a f_L) and then the velocity from Thelen's
  curve (calcdlceN), so each pair is a point of the curve at the state's activation; we check
  both our f_V(v) and our inverse f_V^-1(f) on it, at activations 1, 0.5 and 0.1.

Measured agreement (max |ours - OpenSim| over max |OpenSim| of the curve, these points): where
the formula is OpenSim's it is 3e-14 or better: Millard f_L 2.0e-14, f_PE 4.2e-15, f_V 2.1e-15,
tendon 1.6e-14, 0.1-slope f_V 3.1e-15 and its inverse 6.5e-15 (on 6001-point grids up to
2.2e-13, the size of OpenSim's own tolerance on the Bézier parameter); DeGroote f_V 1.4e-15,
f_V^-1 and tendon exact; Thelen f_L, f_PE exact, tendon 8e-17, f_V 4.0e-16, f_V^-1 9.7e-16 (90
states). The tolerance is 1e-10. Two curves of the "degroote2016" set are deliberately not
DeGrooteFregly2016Muscle's (musclesim's own, assets/README.md §4): f_L uses the published
rounded coefficients (OpenSim the unrounded ones: 2.4e-3 apart at most, near l = 0.61), and
f_PE is zero at l <= 1 where OpenSim's is shifted to vanish at l = 0.2 (0.018 apart at l = 1,
equal at 1.6, OpenSim's 1.6 % lower at 1.9); those two are checked to their measured distance,
and OpenSim's f_PE against its own shifted formula.

Also: numpy and casadi give the same values, casadi's derivatives equal central differences,
the inverses invert, the docstring's table holds, and unknown names raise UsageError.
"""

from __future__ import annotations

import json
import re
import subprocess
import sys
from typing import Any

import casadi as ca
import numpy as np
import pytest

from musclesim.errors import UsageError
from musclesim.model import curve_sets, curves
from musclesim.model.backend import CA, NP, smooth_casadi
from musclesim.model.curve_sets import (
    CURVE_SETS,
    MILLARD2012_INVERTIBLE,
    DeGroote2016Curves,
    Millard2012Curves,
    Thelen2003Curves,
    curve_set,
)

TOL = 1e-10  # relative, where the formula is OpenSim's; measured ~1e-14

# ~30 points per curve, spanning each curve's pieces and the linear extrapolations
L_PTS = np.linspace(0.3, 1.9, 31)  # normalised fibre length
V_PTS = np.linspace(-1.2, 1.2, 31)  # normalised fibre velocity
F_PTS = np.linspace(-0.05, 1.45, 31)  # force-velocity multiplier
LT_PTS = np.linspace(0.99, 1.08, 31)  # normalised tendon length

# Thelen2003Muscle states: (activation, normalised fibre length, normalised tendon length)
THELEN_LENGTH_CASES = [(1.0, float(x), 1.0) for x in L_PTS]  # slack tendon
THELEN_TENDON_CASES = [(1.0, 1.0, float(x)) for x in LT_PTS]
# tendon strains up to about f_V = 1.6 at each activation (f_V = f_T/(a f_L) - f_PE/(a f_L))
THELEN_FV_CASES = [(a, lf, 1.0 + float(x)) for a, top in ((1.0, 0.05), (0.5, 0.034), (0.1, 0.018))
                   for lf in (0.8, 1.0, 1.3) for x in np.linspace(0.0, top, 10)]

_CHILD = r"""
import json, sys
try:
    import opensim as osim
except ImportError as exc:
    print("NO-OPENSIM:", exc, file=sys.stderr)
    sys.exit(3)
osim.Logger.removeFileSink()
osim.Logger.setLevelString("error")
req = json.loads(sys.stdin.read())
L, V, F, LT = req["l"], req["v"], req["f"], req["lt"]
out = {}

mm = osim.Millard2012EquilibriumMuscle()
out["millard"] = {
    "active": [mm.get_ActiveForceLengthCurve().calcValue(x) for x in L],
    "passive": [mm.get_FiberForceLengthCurve().calcValue(x) for x in L],
    "velocity": [mm.get_ForceVelocityCurve().calcValue(x) for x in V],
    "tendon": [mm.get_TendonForceLengthCurve().calcValue(x) for x in LT],
}
inv = osim.ForceVelocityInverseCurve()
fwd = osim.ForceVelocityCurve()
fwd.setCurveShape(inv.getConcentricSlopeAtVmax(), inv.getConcentricSlopeNearVmax(),
                  inv.getIsometricSlope(), inv.getEccentricSlopeAtVmax(),
                  inv.getEccentricSlopeNearVmax(), inv.getMaxEccentricVelocityForceMultiplier())
fwd.setConcentricCurviness(inv.getConcentricCurviness())
fwd.setEccentricCurviness(inv.getEccentricCurviness())
out["millard_invertible"] = {
    "slopes": [inv.getConcentricSlopeAtVmax(), inv.getEccentricSlopeAtVmax()],
    "velocity": [fwd.calcValue(x) for x in V],
    "velocity_inverse": [inv.calcValue(x) for x in F],
}
out["millard_defaults"] = {
    "active": [mm.get_ActiveForceLengthCurve().getMinActiveFiberLength(),
               mm.get_ActiveForceLengthCurve().getTransitionFiberLength(),
               mm.get_ActiveForceLengthCurve().getMaxActiveFiberLength(),
               mm.get_ActiveForceLengthCurve().getShallowAscendingSlope(),
               mm.get_ActiveForceLengthCurve().getMinValue()],
    "tendon_strain": mm.get_TendonForceLengthCurve().getStrainAtOneNormForce(),
    "passive_strain": mm.get_FiberForceLengthCurve().getStrainAtOneNormForce(),
}

dg = osim.DeGrooteFregly2016Muscle()
D = osim.DeGrooteFregly2016Muscle
out["degroote"] = {
    "active": [dg.calcActiveForceLengthMultiplier(x) for x in L],
    "passive": [dg.calcPassiveForceMultiplier(x) for x in L],
    "velocity": [D.calcForceVelocityMultiplier(x) for x in V],
    "velocity_inverse": [D.calcForceVelocityInverseCurve(x) for x in F],
    "tendon": [dg.calcTendonForceMultiplier(x) for x in LT],
    "tendon_strain": dg.get_tendon_strain_at_one_norm_force(),
}

F0, LM0, LTS = 1000.0, 0.1, 0.2
model = osim.Model()
body = osim.Body("slider_body", 1.0, osim.Vec3(0.0), osim.Inertia(0.01))
model.addBody(body)
joint = osim.SliderJoint("slider", model.getGround(), body)
model.addJoint(joint)
mus = osim.Thelen2003Muscle("muscle", F0, LM0, LTS, 0.0)
mus.addNewPathPoint("origin", model.getGround(), osim.Vec3(0.0))
mus.addNewPathPoint("insertion", body, osim.Vec3(0.0))
model.addForce(mus)
state = model.initSystem()
coord = joint.updCoordinate()
thelen = {"properties": [mus.get_FmaxTendonStrain(), mus.get_FmaxMuscleStrain(),
                         mus.get_KshapeActive(), mus.get_KshapePassive(), mus.get_Af(),
                         mus.get_Flen(), mus.get_fv_linear_extrap_threshold()]}
for key in ("length_cases", "tendon_cases", "fv_cases"):
    rows = []
    for a, lf, lt in req["thelen"][key]:
        coord.setValue(state, lf * LM0 + lt * LTS, False)
        mus.setActivation(state, a)
        mus.setFiberLength(state, lf * LM0)
        model.realizeDynamics(state)
        rows.append({"a": mus.getActivation(state),
                     "l": mus.getNormalizedFiberLength(state),
                     "lt": mus.getTendonLength(state) / LTS,
                     "f_active": mus.getActiveForceLengthMultiplier(state),
                     "f_passive": mus.getPassiveForceMultiplier(state),
                     "f_tendon": mus.getTendonForce(state) / F0,
                     "v": mus.getNormalizedFiberVelocity(state),
                     "f_v": mus.getForceVelocityMultiplier(state)})
    thelen[key] = rows
out["thelen"] = thelen
print(json.dumps(out))
"""


@pytest.fixture(scope="module")
def osim() -> dict[str, Any]:
    """OpenSim 4.6's own curve values, computed in a child process (skip without opensim)."""
    request = {"l": L_PTS.tolist(), "v": V_PTS.tolist(), "f": F_PTS.tolist(),
               "lt": LT_PTS.tolist(),
               "thelen": {"length_cases": THELEN_LENGTH_CASES,
                          "tendon_cases": THELEN_TENDON_CASES,
                          "fv_cases": THELEN_FV_CASES}}
    proc = subprocess.run([sys.executable, "-c", _CHILD], input=json.dumps(request),
                          capture_output=True, text=True, timeout=300, check=False)
    if proc.returncode == 3 and "NO-OPENSIM" in proc.stderr:
        pytest.skip("the OpenSim comparisons need the opensim package importable in a child "
                    f"Python ({sys.executable}): {proc.stderr.strip()[-300:]} "
                    "(pip install 'opensim>=4.6', or pip install -e '.[opensim]')")
    assert proc.returncode == 0, proc.stderr[-4000:]
    lines = [ln for ln in proc.stdout.splitlines() if ln.startswith("{")]
    assert lines, proc.stdout[-2000:]
    return json.loads(lines[-1])


def rel(ours: Any, ref: Any) -> float:
    """max |ours - ref| over max |ref| (the scale of the curve)."""
    ours, ref = np.asarray(ours, float), np.asarray(ref, float)
    return float(np.max(np.abs(ours - ref)) / np.max(np.abs(ref)))


def absdiff(ours: Any, ref: Any) -> float:
    return float(np.max(np.abs(np.asarray(ours, float) - np.asarray(ref, float))))


# ----------------------------------------------------------------------------------------------
# Against OpenSim
# ----------------------------------------------------------------------------------------------
MILLARD = CURVE_SETS["millard2012"]
THELEN = CURVE_SETS["thelen2003"]
DEGROOTE = CURVE_SETS["degroote2016"]


@pytest.mark.parametrize(("curve", "x"), [
    ("active", L_PTS), ("passive", L_PTS), ("velocity", V_PTS), ("tendon", LT_PTS)])
def test_millard_matches_opensim(osim, curve, x) -> None:
    fn = {"active": MILLARD.active_force_length, "passive": MILLARD.passive_force_length,
          "velocity": MILLARD.force_velocity, "tendon": MILLARD.tendon_force_length}[curve]
    assert rel(fn(x), osim["millard"][curve]) < TOL


def test_millard_defaults_are_opensims(osim) -> None:
    m = Millard2012Curves()
    d = osim["millard_defaults"]
    assert d["active"] == [m.active_min_norm_fiber_length, m.active_transition_norm_fiber_length,
                           m.active_max_norm_fiber_length, m.active_shallow_ascending_slope,
                           m.active_minimum_value]
    assert d["tendon_strain"] == m.tendon_strain_at_one_norm_force
    assert d["passive_strain"] == m.passive_strain_at_one_norm_force


def test_millard_invertible_matches_opensim(osim) -> None:
    mi = MILLARD2012_INVERTIBLE
    o = osim["millard_invertible"]
    assert o["slopes"] == [mi.fv_concentric_slope_at_vmax, mi.fv_eccentric_slope_at_vmax]
    assert rel(mi.force_velocity(V_PTS), o["velocity"]) < TOL
    assert rel(mi.force_velocity_inverse(F_PTS), o["velocity_inverse"]) < TOL


def test_degroote_same_formulas_match_opensim(osim) -> None:
    o = osim["degroote"]
    assert o["tendon_strain"] == DEGROOTE.tendon_strain_at_one_norm_force
    assert rel(DEGROOTE.force_velocity(V_PTS), o["velocity"]) < TOL
    assert rel(DEGROOTE.force_velocity_inverse(F_PTS), o["velocity_inverse"]) < TOL
    assert rel(DEGROOTE.tendon_force_length(LT_PTS), o["tendon"]) < TOL


def test_degroote_musclesim_curves_differ_from_opensim_as_documented(osim) -> None:
    """musclesim's f_L (rounded published coefficients) and f_PE (zero at l <= 1) are not
    DeGrooteFregly2016Muscle's; measured on these points: f_L 2.36e-3 apart at most (f_L(1) =
    0.99933 against 1), f_PE 0.0182 apart up to l = 1.6 (at l = 1, where OpenSim's shifted
    curve is 0.0182) and 1.6 % beyond (l = 1.9: 7.508 against 7.390)."""
    o = osim["degroote"]
    d_active = absdiff(DEGROOTE.active_force_length(L_PTS), o["active"])
    assert 1e-3 < d_active < 2.5e-3, d_active
    ours, theirs = DEGROOTE.passive_force_length(L_PTS), np.asarray(o["passive"])
    upto = L_PTS <= 1.6
    assert 0.018 < absdiff(ours[upto], theirs[upto]) < 0.0183
    beyond = np.max(np.abs(ours[~upto] / theirs[~upto] - 1.0))
    assert 0.01 < beyond < 0.0161, beyond
    # the passive difference is OpenSim's offset o = exp(kPE (0.2 - 1)/e0), nothing else:
    offset = np.exp(curves.KPE * (0.2 - 1.0) / curves.E0)
    opensim_form = (np.exp(curves.KPE * (L_PTS - 1.0) / curves.E0) - offset) / (
        np.exp(curves.KPE) - offset)
    assert rel(opensim_form, o["passive"]) < TOL


def test_thelen_properties_are_opensims(osim) -> None:
    t = Thelen2003Curves()
    assert osim["thelen"]["properties"] == [
        t.fmax_tendon_strain, t.fmax_muscle_strain, t.kshape_active, t.kshape_passive, t.af,
        t.flen, t.fv_linear_extrap_threshold]


def _rows(osim, key: str) -> dict[str, np.ndarray]:
    rows = osim["thelen"][key]
    return {k: np.array([r[k] for r in rows]) for k in rows[0]}


def test_thelen_force_length_matches_opensim(osim) -> None:
    r = _rows(osim, "length_cases")
    np.testing.assert_allclose(r["l"], L_PTS, rtol=1e-12)  # the state holds the fibre length
    assert rel(THELEN.active_force_length(r["l"]), r["f_active"]) < TOL
    assert rel(THELEN.passive_force_length(r["l"]), r["f_passive"]) < TOL
    assert np.count_nonzero(r["f_passive"]) >= 10  # both pieces visited


def test_thelen_tendon_matches_opensim(osim) -> None:
    r = _rows(osim, "tendon_cases")
    strain = r["lt"] - 1.0
    etoe = THELEN.tendon_toe_strain
    assert (strain < 0).any() and ((strain > 0) & (strain < etoe)).any() and (strain > etoe).any()
    assert rel(THELEN.tendon_force_length(r["lt"]), r["f_tendon"]) < TOL


def test_thelen_force_velocity_matches_opensim(osim) -> None:
    r = _rows(osim, "fv_cases")
    f0 = THELEN.fv_linear_extrap_threshold * THELEN.flen
    f = r["f_v"]
    # every piece of the curve is visited: below 0, shortening, lengthening, past 0.95 Flen
    assert (f < 0).any() and ((f > 0) & (f < 1)).any() and ((f > 1) & (f < f0)).any()
    assert (f > f0).any()
    assert rel(THELEN.force_velocity_inverse(f, activation=r["a"]), r["v"]) < TOL
    assert rel(THELEN.force_velocity(r["v"], activation=r["a"]), f) < TOL


# ----------------------------------------------------------------------------------------------
# numpy = casadi, derivatives, inverses
# ----------------------------------------------------------------------------------------------
SETS = {**CURVE_SETS, "millard2012_invertible": MILLARD2012_INVERTIBLE}
CURVES = {"active_force_length": L_PTS, "passive_force_length": L_PTS,
          "force_velocity": V_PTS, "force_velocity_inverse": F_PTS,
          "tendon_force_length": LT_PTS}


def _case_iter():
    for set_name, cs in SETS.items():
        for curve in CURVES:
            if curve == "force_velocity_inverse" and not cs.has_force_velocity_inverse:
                continue
            yield pytest.param(cs, curve, id=f"{set_name}-{curve}")


CASES = list(_case_iter())


def _casadi(cs, curve: str, xp=CA, **kw) -> tuple[ca.Function, ca.Function]:
    x = ca.SX.sym("x")
    y = getattr(cs, curve)(x, xp, **kw)
    return ca.Function("f", [x], [y]), ca.Function("df", [x], [ca.jacobian(y, x)])


def _evaluate(fn: ca.Function, xs: np.ndarray) -> np.ndarray:
    return np.array(fn.map(len(xs))(xs[None, :])).ravel()


@pytest.mark.parametrize(("cs", "curve"), CASES)
def test_numpy_equals_casadi(cs, curve) -> None:
    x = CURVES[curve]
    f, _ = _casadi(cs, curve)
    np.testing.assert_allclose(_evaluate(f, x), getattr(cs, curve)(x, NP), rtol=1e-13,
                               atol=1e-14)


def test_thelen_numpy_equals_casadi_with_symbolic_activation() -> None:
    v, a = ca.SX.sym("v"), ca.SX.sym("a")
    fn = ca.Function("f", [v, a], [THELEN.force_velocity(v, CA, activation=a),
                                   THELEN.force_velocity_inverse(v, CA, activation=a)])
    for av in (1.0, 0.4, 0.05):
        fwd, inv = fn.map(len(V_PTS))(V_PTS[None, :], av)
        np.testing.assert_allclose(np.array(fwd).ravel(),
                                   THELEN.force_velocity(V_PTS, activation=av), rtol=1e-13)
        np.testing.assert_allclose(np.array(inv).ravel(),
                                   THELEN.force_velocity_inverse(V_PTS, activation=av),
                                   rtol=1e-13, atol=1e-15)


# points away from the kinks (Thelen f_V at v = 0, the passive and tendon curves at 1)
_RNG = np.random.default_rng(20250620)
DERIV_PTS = {"active_force_length": _RNG.uniform(0.35, 1.85, 25),
             "passive_force_length": _RNG.uniform(1.01, 1.85, 25),
             "force_velocity": np.r_[_RNG.uniform(-1.15, -0.01, 12), _RNG.uniform(0.01, 1.15, 13)],
             "force_velocity_inverse": np.r_[_RNG.uniform(-0.04, 0.99, 12),
                                             _RNG.uniform(1.01, 1.44, 13)],
             "tendon_force_length": _RNG.uniform(1.001, 1.08, 25)}


@pytest.mark.parametrize(("cs", "curve"), CASES)
def test_casadi_derivative_equals_central_differences(cs, curve) -> None:
    x = DERIV_PTS[curve]
    _, df = _casadi(cs, curve)
    h = 1e-6
    fn = getattr(cs, curve)
    central = (fn(x + h) - fn(x - h)) / (2.0 * h)
    exact = _evaluate(df, x)
    scale = max(float(np.max(np.abs(central))), 1e-3)
    assert np.max(np.abs(exact - central)) / scale < 1e-6, (exact, central)


@pytest.mark.parametrize("cs", [s for s in SETS.values() if s.has_force_velocity_inverse],
                         ids=lambda s: s.name)
def test_inverse_inverts(cs) -> None:
    v = np.linspace(-1.0, 1.0, 41) if cs.name != "millard2012" else np.linspace(-0.99, 0.99, 41)
    np.testing.assert_allclose(cs.force_velocity_inverse(cs.force_velocity(v)), v, atol=1e-12)


def test_thelen_activation_scales_velocity() -> None:
    v = np.linspace(-1.2, 1.2, 25)
    for a in (0.2, 0.6):
        c = 0.25 + 0.75 * a
        np.testing.assert_allclose(THELEN.force_velocity(v, activation=a),
                                   THELEN.force_velocity(v / c), rtol=1e-15)


def test_millard_default_has_no_inverse() -> None:
    assert not MILLARD.has_force_velocity_inverse
    with pytest.raises(UsageError, match="MILLARD2012_INVERTIBLE"):
        MILLARD.force_velocity_inverse(1.0)


def test_smoothed_namespace_keeps_the_sets_close() -> None:
    """A smoothed casadi namespace (direct collocation) moves the kinked curves by at most the
    kink width's order."""
    xs = smooth_casadi(1.0)
    for cs, curve in ((THELEN, "passive_force_length"), (THELEN, "tendon_force_length"),
                      (DEGROOTE, "passive_force_length")):
        f, _ = _casadi(cs, curve, xp=xs)
        x = CURVES[curve]
        assert np.max(np.abs(_evaluate(f, x) - getattr(cs, curve)(x))) < 0.05


# ----------------------------------------------------------------------------------------------
# The registry, the degroote2016 delegation, the docstring table
# ----------------------------------------------------------------------------------------------
def test_curve_set_returns_the_registered_sets() -> None:
    assert list(CURVE_SETS) == ["degroote2016", "thelen2003", "millard2012"]
    for name, cs in CURVE_SETS.items():
        assert curve_set(name) is cs
        assert cs.name == name
    with pytest.raises(TypeError):
        CURVE_SETS["other"] = DeGroote2016Curves()  # type: ignore[index]


@pytest.mark.parametrize("name", ["thelen", "Millard2012", "", "degroote"])
def test_unknown_name_raises_usage_error(name) -> None:
    with pytest.raises(UsageError) as info:
        curve_set(name)
    msg = str(info.value)
    assert repr(name) in msg
    assert "valid: degroote2016, thelen2003, millard2012" in msg


def test_non_string_name_raises_usage_error() -> None:
    with pytest.raises(UsageError, match="valid: "):
        curve_set(None)  # type: ignore[arg-type]


def test_degroote2016_is_curves_py() -> None:
    x = np.linspace(0.2, 2.0, 50)
    v = np.linspace(-1.0, 1.0, 50)
    assert np.array_equal(DEGROOTE.active_force_length(x), curves.active_force_length(x))
    assert np.array_equal(DEGROOTE.passive_force_length(x), curves.passive_force_length(x))
    assert np.array_equal(DEGROOTE.force_velocity(v), curves.force_velocity(v))
    f = np.linspace(0.0, 1.7, 50)
    assert np.array_equal(DEGROOTE.force_velocity_inverse(f), curves.force_velocity_inverse(f))
    assert DEGROOTE.tendon_force_length(1.0) == pytest.approx(0.0, abs=1e-15)
    assert DEGROOTE.tendon_force_length(1.049) == pytest.approx(1.0, rel=1e-14)


def test_invalid_parameters_raise_usage_error() -> None:
    with pytest.raises(UsageError, match="flen"):
        Thelen2003Curves(flen=0.9)
    with pytest.raises(UsageError, match="fv_linear_extrap_threshold"):
        Thelen2003Curves(fv_linear_extrap_threshold=1.2)
    with pytest.raises(UsageError, match="curviness"):
        Millard2012Curves(tendon_curviness=1.5)
    with pytest.raises(UsageError, match="active"):
        Millard2012Curves(active_transition_norm_fiber_length=1.2)
    with pytest.raises(UsageError, match="tendon_strain"):
        DeGroote2016Curves(tendon_strain_at_one_norm_force=0.0)


def test_docstring_table_holds() -> None:
    """The table of values in the module docstring is what the sets compute (4 decimals)."""
    doc = curve_sets.__doc__
    assert doc is not None
    rows = re.findall(r"^\s+(degroote2016|thelen2003|millard2012)((?:\s+[-\d.]+){9})\s*$", doc,
                      flags=re.M)
    assert [r[0] for r in rows] == ["degroote2016", "thelen2003", "millard2012"]
    for name, numbers in rows:
        cs = curve_set(name)
        computed = [cs.active_force_length(0.5), cs.active_force_length(1.0),
                    cs.active_force_length(1.5), cs.passive_force_length(1.0),
                    cs.passive_force_length(1.5), cs.force_velocity(-0.5),
                    cs.force_velocity(0.0), cs.force_velocity(0.5),
                    cs.tendon_force_length(1.03)]
        printed = [float(s) for s in numbers.split()]
        np.testing.assert_allclose(computed, printed, atol=5.01e-5, err_msg=name)
