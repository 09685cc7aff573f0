"""The ``executor=`` path on a dask.distributed cluster of two worker *processes*.

(a) the finite-difference gradient of a numpy-backend problem, its perturbed integrations split
over the workers, equals the in-process one; (b) a multi-start, one ``solve`` per initial guess
submitted to the workers, returns the same solutions as solving them one after another here.
"Equal" is to round-off (1e-12): a fresh worker process and this one (after other tests loaded
casadi, Pinocchio, ...) have been seen to differ in the last bit of an SLSQP iterate.
Skips only when the optional ``dask`` extra (dask[distributed]) is not installed.
"""

from __future__ import annotations

import os
import sys

import numpy as np
import pytest

from musclesim.ocp import ParameterOptimization, Problem, evaluate_gradient, solve

distributed = pytest.importorskip("distributed")


# A small nonlinear problem (damped pendulum swung up by a bounded torque), module-level
# functions so that the workers can unpickle them.
def _f(t, x, u):
    return np.array([x[1], -np.sin(x[0]) - 0.2 * x[1] + u[0]])


def _L(t, x, u):
    return 0.5 * (0.1 * u[0] ** 2 + x[1] ** 2)


def _phi(tf, xf):
    return 5.0 * (xf[0] - 1.0) ** 2


def problem() -> Problem:
    return Problem(dynamics=_f, x0=(0.0, 0.0), state_names=["theta", "omega"],
                   control_names=["tau"], final_time=3.0, running_cost=_L, terminal_cost=_phi,
                   control_bounds={"tau": (-0.5, 0.5)}, name="pendulum")


@pytest.fixture(scope="module")
def executor():
    import cloudpickle

    cloudpickle.register_pickle_by_value(sys.modules[__name__])
    cluster = distributed.LocalCluster(processes=True, n_workers=2, threads_per_worker=1,
                                       dashboard_address=None)
    client = distributed.Client(cluster)
    try:
        yield client.get_executor()
    finally:
        client.close()
        cluster.close()


def test_gradient_on_workers_equals_serial(executor) -> None:
    assert executor.submit(os.getpid).result() != os.getpid()  # really another process
    z = np.linspace(-0.4, 0.4, 9)
    serial = evaluate_gradient(problem(), ParameterOptimization(nodes=9, steps=120,
                                                                verbose=False), z)
    remote = evaluate_gradient(problem(), ParameterOptimization(
        nodes=9, steps=120, executor=executor, verbose=False), z)
    assert remote["integrations"] == serial["integrations"] == 10
    np.testing.assert_allclose(remote["dJ"], serial["dJ"], rtol=1e-12, atol=0)
    assert remote["J"] == pytest.approx(serial["J"], rel=1e-14)


def test_multistart_on_workers_equals_serial(executor) -> None:
    method = ParameterOptimization(nodes=5, steps=60, max_iter=40, verbose=False)
    starts = [np.full(5, v) for v in (-0.3, 0.0, 0.3)]
    futures = [executor.submit(solve, problem(), method, z0) for z0 in starts]
    remote = [f.result() for f in futures]
    here = [solve(problem(), method, z0) for z0 in starts]
    for r, s in zip(remote, here, strict=True):
        assert r.success == s.success
        assert r.J == pytest.approx(s.J, rel=1e-12)
        np.testing.assert_allclose(r.z, s.z, rtol=1e-12, atol=1e-15)
        assert r.nit == s.nit
    assert all(s.success for s in here)
