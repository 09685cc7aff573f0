"""The states-and-controls file for ``opensim.MocoTrajectory`` (``musclesim.exchange.moco``),
read by OpenSim 4.6's Moco classes in a child process.

Oracles: what ``MocoTrajectory(path)`` reads (the numbers of states, controls and times, the
other column groups empty, the names, every value) against the trajectory written;
``MocoTrajectory.isCompatible`` with a ``MocoProblem`` on the exported model (its state and
control names are the model's); the COM of ``exportToStatesTrajectory(model)`` against
musclesim's.
"""

from __future__ import annotations

import importlib.util
import types

import numpy as np
import pytest

import musclesim as ms
from musclesim.errors import UsageError
from musclesim.exchange import export_osim, state_labels
from musclesim.exchange.moco import control_labels, write_moco_trajectory
from musclesim.trajectory import Trajectory

needs_opensim = pytest.mark.skipif(
    importlib.util.find_spec("opensim") is None,
    reason="needs the opensim package (pip install -e '.[opensim]')")


@pytest.fixture(scope="module")
def model():
    return ms.load_model()


@pytest.fixture(scope="module")
def traj(model) -> Trajectory:
    """A cheap forward simulation from standing (RK4, 40 ms) with varying excitations."""
    return ms.simulate(model, model.standing_state(),
                       lambda t: 0.2 + 0.5 * t * np.arange(1, 9) / 8.0 * 25.0, t_final=0.04,
                       scheme="rk4", dt=2e-4, record_every=10)


@pytest.fixture(scope="module")
def moco(model, traj, tmp_path_factory):
    from musclesim.exchange.opensim_oracle import opensim_evaluate

    out = tmp_path_factory.mktemp("moco")
    osim = export_osim(model, out / "jumper.osim")
    path = write_moco_trajectory(model, traj, out / "moco_trajectory.sto")
    answer = opensim_evaluate({"model": str(osim), "moco_trajectory": str(path)})
    return types.SimpleNamespace(path=path, got=answer["moco_trajectory"])


@needs_opensim
def test_moco_trajectory_reads_the_counts_and_times(moco, model, traj):
    got = moco.got
    assert (got["num_states"], got["num_controls"], got["num_times"]) == (
        len(model.state_names), len(model.control_names), len(traj.t))
    assert (got["num_input_controls"], got["num_multipliers"], got["num_derivatives"],
            got["num_parameters"]) == (0, 0, 0, 0)
    # MocoTrajectory.write of what it read: the same counts as our header
    ours = header_of(moco.path)
    for key in ("num_states", "num_controls", "num_input_controls", "num_multipliers",
                "num_derivatives", "num_slacks", "num_parameters", "inDegrees"):
        assert got["rewritten_header"][key] == ours[key], key
    assert np.array_equal(got["time"], traj.t)


@needs_opensim
def test_moco_trajectory_names_are_the_exported_models(moco, model):
    got = moco.got
    assert got["state_names"] == [state_labels(model)[s] for s in model.state_names]
    assert got["control_names"] == [control_labels(model)[c] for c in model.control_names]
    assert got["compatible_with_model"] is True  # MocoTrajectory.isCompatible(problem rep)


@needs_opensim
def test_moco_trajectory_values_round_trip(moco, model, traj):
    states, controls = np.array(moco.got["states"]), np.array(moco.got["controls"])
    expected = traj.x.copy()
    nF = slice(2 * model.nq + model.n_muscles, None)
    expected[:, nF] = traj.x[:, nF] / model.muscles.F0  # normalized_tendon_force
    assert np.array_equal(states, expected)
    assert np.array_equal(controls, traj.u)
    assert np.ptp(controls, axis=0).min() > 0.01  # the excitations vary: a real check


@needs_opensim
def test_moco_states_trajectory_on_the_model(moco, model, traj):
    """exportToStatesTrajectory(model): OpenSim's COM along the states is musclesim's."""
    assert np.array_equal(moco.got["states_trajectory_times"], traj.t)
    com = np.array(moco.got["states_trajectory_com"])
    ours = np.array([model.center_of_mass(x)[0] for x in traj.x])
    assert np.max(np.abs(com[:, :2] - ours)) < 1e-12  # m; measured 3e-16
    assert np.max(np.abs(com[:, 2])) < 1e-12


def header_of(path) -> dict[str, str]:
    return dict(ln.split("=", 1) for ln in path.read_text().split("endheader")[0].splitlines()
                if "=" in ln)


def test_header_keys(model, traj, tmp_path):
    header = header_of(write_moco_trajectory(model, traj, tmp_path / "m.sto"))
    assert header["num_states"] == "24" and header["num_controls"] == "8"
    assert all(header[f"num_{g}"] == "0" for g in ("input_controls", "multipliers",
                                                   "derivatives", "slacks", "parameters"))
    assert header["inDegrees"] == "no"


def test_bad_input_is_named(model, traj, tmp_path):
    short = Trajectory(traj.t, traj.x[:, :4], traj.u, model.state_names[:4],
                       model.control_names)
    with pytest.raises(UsageError, match="lacks 20 signal"):
        write_moco_trajectory(model, short, tmp_path / "m.sto")
    with pytest.raises(UsageError, match="is a folder"):
        write_moco_trajectory(model, traj, tmp_path)
    empty = Trajectory(np.empty(0), np.empty((0, 24)), np.empty((0, 8)), model.state_names,
                       model.control_names)
    with pytest.raises(UsageError, match="no samples"):
        write_moco_trajectory(model, empty, tmp_path / "e.sto")
