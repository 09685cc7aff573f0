"""musclesim.exchange.osim_paths (the muscle paths of any .osim) against OpenSim 4.6.

Models: the two published ones of assets/opensim_models: gait10dof18musc (18 Millard muscles,
ConditionalPathPoints on the hips and knees, MovingPathPoints of the knee angles on the tibias)
and leg6dof9musc (9 Thelen muscles, the same point types, and a patella whose coordinate a
CoordinateCouplerConstraint ties to the knee angle). Neither has a PathWrap (their
PathWrapSets and WrapObjectSets are empty; checked below).

At 8 postures per model (independent coordinates uniform in their ranges, the dependent ones
from the couplings, so every state satisfies OpenSim's constraints), OpenSim in a child process
(:mod:`musclesim.exchange.opensim_oracle`'s ``paths`` request) gives each muscle's
``getLength`` and ``getGeometryPath().getLength`` after ``realizePosition``, its current path's
points and ``computeMomentArm(state, coordinate)`` for every coordinate. Compared:

- lengths, relative (asserted 1e-10; measured 4.0e-15 gait10dof18musc, 1.4e-15 leg6dof9musc);
- the active points (the current path) by name;
- moment arms, absolute in m (asserted 1e-7; measured 7.1e-16, 4.6e-16): about every independent
  coordinate OpenSim's is -∂l/∂q_i through the couplings (its MomentArmSolver's coupling vector
  is that column of ∂u/∂v_i); about the patella's coordinate knee_angle_pat_r (dependent,
  = knee_angle_r) OpenSim's is the knee's divided by the coupler's slope
  (:meth:`OsimPaths.opensim_moment_arms`);
- in the mobilities (every coordinate independent), the moment arms projected on the
  independent coordinates equal the coupled ones (Gᵀ f = r);

and without OpenSim: the moment arms equal central differences of the lengths, the casadi
lengths and moment arms equal numpy's, a ConditionalPathPoint switches at its range end plus
OpenSim's 1e-5 (OpenSim's lengths on both sides too), a PathWrap and an unknown point class
raise ModelFileError naming the element and its line.
"""

from __future__ import annotations

import importlib.util
from pathlib import Path

import numpy as np
import pytest

from musclesim.errors import ModelFileError
from musclesim.exchange.opensim_oracle import opensim_evaluate
from musclesim.exchange.osim_paths import CONDITIONAL_TOLERANCE, OsimPaths, read_osim_paths

HAS_OPENSIM = importlib.util.find_spec("opensim") is not None
needs_opensim = pytest.mark.skipif(not HAS_OPENSIM, reason="opensim is not installed")

MODELS = Path(__file__).resolve().parents[1] / "assets" / "opensim_models"
CASES = ["gait10dof18musc", "leg6dof9musc"]
N_STATES = 8
LENGTH_TOL = 1e-10  # relative
ARM_TOL = 1e-7  # m


def postures(paths: OsimPaths, n: int, seed: int) -> list[np.ndarray]:
    sk = paths.skeleton
    rng = np.random.default_rng(seed)
    return [np.array([rng.uniform(*sk.coordinates[c].range) for c in sk.coordinate_names])
            for _ in range(n)]


def opensim_rows(paths: OsimPaths, qis: list[np.ndarray]) -> dict:
    sk = paths.skeleton
    states = [dict(zip(sk.mobility_names, sk.mobility_state(qi)[0].tolist(), strict=True))
              for qi in qis]
    return opensim_evaluate({"model": sk.source, "paths": {"states": states}})["paths"]


@pytest.fixture(scope="module", params=CASES)
def case(request) -> dict:
    name = request.param
    paths = read_osim_paths(MODELS / f"{name}.osim")
    qis = postures(paths, N_STATES, seed=40 + CASES.index(name))
    answer = opensim_rows(paths, qis) if HAS_OPENSIM else None
    return {"name": name, "paths": paths, "qis": qis, "answer": answer}


def test_reads_every_muscle(case):
    paths, name = case["paths"], case["name"]
    counts = {"gait10dof18musc": 18, "leg6dof9musc": 9}
    assert len(paths.paths) == counts[name]
    kinds = {pt.kind for p in paths.paths for pt in p.points}
    assert kinds == {"PathPoint", "ConditionalPathPoint", "MovingPathPoint"}
    assert paths.notes == []  # no wrap objects on the bodies either
    text = (MODELS / f"{name}.osim").read_text()
    assert "<PathWrap " not in text and "<PathWrap>" not in text


@needs_opensim
def test_muscle_names(case):
    assert case["answer"]["muscles"] == case["paths"].names


@needs_opensim
def test_lengths_and_current_paths(case):
    paths, ans = case["paths"], case["answer"]
    worst = 0.0
    for qi, row in zip(case["qis"], ans["states"], strict=True):
        mine = paths.lengths(qi)
        for key in ("lengths", "path_lengths"):
            ref = np.array([row[key][n] for n in paths.names])
            worst = max(worst, float(np.max(np.abs(mine - ref) / ref)))
        assert paths.active_points(qi) == row["points"]
    print(f"{case['name']}: lengths max rel {worst:.1e}")
    assert worst <= LENGTH_TOL


@needs_opensim
def test_moment_arms(case):
    paths, ans = case["paths"], case["answer"]
    sk = paths.skeleton
    indep, dep = 0.0, 0.0
    for qi, row in zip(case["qis"], ans["states"], strict=True):
        r = paths.moment_arms(qi)
        expected = paths.opensim_moment_arms(qi)
        for m, n in enumerate(paths.names):
            for k, c in enumerate(sk.coordinate_names):
                assert expected[c][m] == r[m, k]
                indep = max(indep, abs(r[m, k] - row["moment_arms"][n][c]))
            for c in set(sk.mobility_names) - set(sk.coordinate_names):
                dep = max(dep, abs(expected[c][m] - row["moment_arms"][n][c]))
    print(f"{case['name']}: moment arms (independent coordinates) max abs {indep:.1e} m"
          + (f", dependent coordinates {dep:.1e} m" if dep else ""))
    assert indep <= ARM_TOL and dep <= ARM_TOL
    if case["name"] == "leg6dof9musc":  # the patella's coordinate, OpenSim's = the knee's
        assert sk.coupled_coordinates["knee_angle_pat_r"][0] == "knee_angle_r"
        row = ans["states"][0]
        knee = [row["moment_arms"][n]["knee_angle_r"] for n in paths.names]
        pat = [row["moment_arms"][n]["knee_angle_pat_r"] for n in paths.names]
        assert np.max(np.abs(np.array(knee))) > 0.01
        assert np.allclose(knee, pat, rtol=0, atol=1e-12)


def test_mobility_moment_arms_project_to_the_coupled_ones(case):
    paths = case["paths"]
    sk = paths.skeleton
    cm = sk.coupled()
    worst = 0.0
    for qi in case["qis"]:
        q, _ = sk.mobility_state(qi)
        f = paths.mobility_moment_arms(q)
        G = np.asarray(cm.coupling_jacobian(qi), float)[sk.mobility_index()]
        worst = max(worst, float(np.max(np.abs(f @ G - paths.moment_arms(qi)))))
    assert worst <= 1e-14


def test_moment_arms_are_minus_the_length_derivatives(case):
    """Central differences (step 1e-6) of the lengths; a component whose active points change
    within the step is skipped."""
    paths = case["paths"]
    h = 1e-6
    worst, skipped = 0.0, 0
    for qi in case["qis"]:
        r = paths.moment_arms(qi)
        base = paths.active_points(qi)
        for k in range(qi.size):
            e = np.zeros(qi.size)
            e[k] = h
            same = (paths.active_points(qi + e) == base == paths.active_points(qi - e))
            if not same:
                skipped += 1
                continue
            fd = -(paths.lengths(qi + e) - paths.lengths(qi - e)) / (2 * h)
            worst = max(worst, float(np.max(np.abs(fd - r[:, k]))))
    print(f"{case['name']}: moment arms vs central differences max abs {worst:.1e} m "
          f"({skipped} columns skipped)")
    assert worst <= 1e-8


def test_casadi_equals_numpy(case):
    paths = case["paths"]
    fn = paths.casadi_function()
    worst_l, worst_r = 0.0, 0.0
    for qi in case["qis"]:
        lengths, arms = (np.asarray(v, float) for v in fn(qi))
        l_np, r_np = paths.lengths_and_moment_arms(qi)
        worst_l = max(worst_l, float(np.max(np.abs(lengths.ravel() - l_np))))
        worst_r = max(worst_r, float(np.max(np.abs(arms - r_np))))
    print(f"{case['name']}: casadi vs numpy lengths {worst_l:.1e} m, moment arms "
          f"{worst_r:.1e} m")
    assert worst_l <= 1e-14 and worst_r <= 1e-13


def _switch_states(paths: OsimPaths) -> tuple[str, str, list[np.ndarray]]:
    """rect_fem_r-P2 (active for knee_angle_r in [r0, r1]): the knee just inside and just
    outside r1 + OpenSim's 1e-5, and at r1 itself."""
    sk = paths.skeleton
    pt = next(p for p in paths.path("rect_fem_r").points if p.name == "rect_fem_r-P2")
    assert pt.kind == "ConditionalPathPoint"
    c, _, hi = pt.condition
    assert c == "knee_angle_r"
    k = sk.coordinate_names.index(c)
    qi = np.array([0.5 * sum(sk.coordinates[n].range) for n in sk.coordinate_names])
    out = []
    for value in (hi, hi + 0.5 * CONDITIONAL_TOLERANCE, hi + 1.5 * CONDITIONAL_TOLERANCE):
        x = qi.copy()
        x[k] = value
        out.append(x)
    return "rect_fem_r", pt.name, out


def test_conditional_point_switches_at_its_range_end():
    paths = read_osim_paths(MODELS / "leg6dof9musc.osim")
    muscle, point, states = _switch_states(paths)
    m = paths.names.index(muscle)
    active = [point in paths.active_points(x)[muscle] for x in states]
    assert active == [True, True, False]
    lengths = [paths.lengths(x)[m] for x in states]
    # a jump far larger than the change over 1e-5 rad of knee angle
    slope = abs(paths.moment_arms(states[1])[m]).max()
    assert abs(lengths[2] - lengths[1]) > 100 * slope * CONDITIONAL_TOLERANCE
    fn = paths.casadi_function()
    for x, ref in zip(states, lengths, strict=True):
        assert abs(float(fn(x)[0][m]) - ref) <= 1e-14


@needs_opensim
def test_conditional_switch_matches_opensim():
    paths = read_osim_paths(MODELS / "leg6dof9musc.osim")
    muscle, point, states = _switch_states(paths)
    ans = opensim_rows(paths, states)
    for x, row in zip(states, ans["states"], strict=True):
        assert (point in row["points"][muscle]) == (point in paths.active_points(x)[muscle])
        ref = np.array([row["lengths"][n] for n in paths.names])
        assert np.max(np.abs(paths.lengths(x) - ref) / ref) <= LENGTH_TOL


def _line(text: str, at: int) -> int:
    return text[:at].count("\n") + 1


def test_path_wrap_raises(tmp_path):
    """A PathWrap in rect_fem_r's (empty) PathWrapSet."""
    text = (MODELS / "leg6dof9musc.osim").read_text()
    at = text.index("<PathWrapSet>", text.index('<Thelen2003Muscle name="rect_fem_r">'))
    empty = "<PathWrapSet>\n\t\t\t\t\t\t\t<objects />"
    assert text[at:].startswith(empty)
    wrap = ('<PathWrapSet>\n<objects><PathWrap name="rf_wrap"><wrap_object>patella_cyl'
            "</wrap_object></PathWrap></objects>")
    path = tmp_path / "wrapped.osim"
    path.write_text(text[:at] + wrap + text[at + len(empty):], encoding="utf-8")
    with pytest.raises(ModelFileError) as err:
        read_osim_paths(path)
    msg = str(err.value)
    assert "PathWrap" in msg and "rf_wrap" in msg and f"row {_line(text, at) + 1}" in msg, msg


def test_unknown_point_class_raises(tmp_path):
    """soleus_r-P1 renamed to a class the reader does not know."""
    text = (MODELS / "leg6dof9musc.osim").read_text()
    old = '<PathPoint name="soleus_r-P1">'
    at = text.index(old)
    end = text.index("</PathPoint>", at)
    edited = (text[:at] + '<FancyPathPoint name="soleus_r-P1">' + text[at + len(old):end]
              + "</FancyPathPoint>" + text[end + len("</PathPoint>"):])
    path = tmp_path / "fancy.osim"
    path.write_text(edited, encoding="utf-8")
    with pytest.raises(ModelFileError) as err:
        read_osim_paths(path)
    msg = str(err.value)
    assert "FancyPathPoint" in msg and "soleus_r-P1" in msg and f"row {_line(text, at)}" in msg
