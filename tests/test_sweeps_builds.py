"""The sweeps' two builds: the unoptimised one a first use compiles at once (-O0, ~2 s) and the
optimised one built meanwhile in the background (-O3 -march=native -ffp-contract=off) compute
bit-identical forward and reverse sweeps of the jump, so swapping one for the other mid-solve
changes no result; the swap happens once the optimised library is in place; a process that
exits while a background build runs leaves no compiler and no scratch folder behind."""

from __future__ import annotations

import os
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import numpy as np
import pytest

from musclesim.native import compiled
from musclesim.native.compiled import compilation_enabled
from musclesim.native.sweeps import FAST_FLAGS, FLAGS, StepSweeps
from musclesim.ocp import ParameterOptimization
from musclesim.ocp.transcription import transcribe

pytestmark = pytest.mark.skipif(not compilation_enabled(), reason="needs a C compiler")
ROOT = Path(__file__).resolve().parents[1]


def _sweep(sw: StepSweeps, y0, C):
    Y, O, done = sw.forward(y0, C)
    seeds = np.random.default_rng(0).normal(size=(done, sw.no, sw.nadj))
    Cbar, lam = sw.reverse(Y, C, seeds)
    return Y[: done + 1], O[:done], Cbar, lam


def test_fast_and_optimised_builds_are_bit_identical(jump_small, monkeypatch):
    monkeypatch.setenv("MUSCLESIM_BACKGROUND_BUILD", "1")  # the default (conftest: "fast")
    sh = jump_small.sh_compiled if jump_small.compiled is not None else jump_small.sh_loop
    step, nadj = sh.map.step, sh.engine.nadj
    C = sh.controls.values(jump_small.z0)
    fast = StepSweeps(step, nadj=nadj, flags=FAST_FLAGS)
    best = StepSweeps(step, nadj=nadj, flags=FLAGS)
    if best.upgrade is not None:  # first use of this cache: wait for the optimised build
        compiled.wait_for_background_builds()
        best._swap_when_ready()
    assert "-O0" not in str(best.library) and fast.library != best.library
    a, b = _sweep(fast, sh.map.y0, C), _sweep(best, sh.map.y0, C)
    assert a[0].shape[0] > 100  # the jump ran
    for x, y in zip(a, b, strict=True):
        assert np.array_equal(x, y)


def _min_time_step():
    import casadi as ca

    from musclesim.ocp import FreeFinalTime, Problem

    problem = Problem(dynamics=lambda t, x, u: ca.vertcat(x[1], u[0]), x0=(0.0, 0.0),
                      state_names=["p", "v"], control_names=["a"],
                      final_time=FreeFinalTime(0.5, 4.0, 2.0),
                      terminal_equality=lambda t, x: ca.vertcat(x[0] - 1.0, x[1]),
                      terminal_cost=lambda t, x: t, control_bounds={"a": (-1.0, 1.0)},
                      backend="casadi", name="sweeps_swap_probe")
    sh = transcribe(problem, ParameterOptimization(nodes=5, steps=40, verbose=False)).shooting
    return sh


def test_first_use_runs_the_fast_build_and_swaps_in_the_optimised(tmp_path, monkeypatch):
    monkeypatch.setenv("MUSCLESIM_CACHE", str(tmp_path))
    monkeypatch.setenv("MUSCLESIM_BACKGROUND_BUILD", "1")
    sh = _min_time_step()
    sw = StepSweeps(sh.map.step, nadj=2)
    assert sw.upgrade is not None and sw.upgrade != sw.library
    first = sw.library
    C = sh.controls.values(np.r_[np.linspace(1, -1, 5), 2.0])
    a = _sweep(sw, sh.map.y0, C)
    deadline = time.time() + 120
    while not sw.upgrade.exists() and time.time() < deadline:  # this library's build only
        time.sleep(0.05)
    b = _sweep(sw, sh.map.y0, C)  # the sweep after the build swaps first
    assert sw.upgrade is None and sw.library != first and sw.library.exists()
    for x, y in zip(a, b, strict=True):
        assert np.array_equal(x, y)
    # the next process finds the optimised build and uses it at once
    again = StepSweeps(sh.map.step, nadj=2)
    assert again.upgrade is None and again.library == sw.library


def _child(then: str = "") -> str:
    """A child process that starts the jump's optimised sweeps build (~18 s) in the background,
    prints "started", then runs ``then``."""
    return textwrap.dedent(f"""
        import sys, time
        sys.path.insert(0, {str(ROOT / "tests")!r})
        import musclesim as ms
        from musclesim.native.sweeps import StepSweeps
        from musclesim.tasks import cmj as C
        from musclesim.ocp.transcription import transcribe
        model = ms.load_model()
        p = C.build_problem(model).with_horizon(1.0).problem
        sh = transcribe(p, C.method(model, nodes=6, steps=800, verbose=False)).shooting
        sw = StepSweeps(sh.map.step, nadj=sh.engine.nadj)
        assert sw.upgrade is not None and not sw.upgrade.exists()
        print("started", flush=True)
    """) + then


def _env(tmp_path: Path) -> dict[str, str]:
    return dict(os.environ, MUSCLESIM_CACHE=str(tmp_path), MUSCLESIM_BACKGROUND_BUILD="1",
                PYTHONPATH=str(ROOT) + os.pathsep + os.environ.get("PYTHONPATH", ""))


def test_an_exiting_process_leaves_no_compiler_behind(tmp_path):
    """The jump's optimised build takes ~18 s; the child exits right after starting it."""
    child, env = _child(), _env(tmp_path)
    out = subprocess.run([sys.executable, "-c", child], env=env, capture_output=True,
                         text=True, timeout=300)
    assert out.returncode == 0 and "started" in out.stdout, out.stderr
    time.sleep(1.0)
    ps = subprocess.run(["ps", "-eww", "-o", "args"], capture_output=True, text=True).stdout
    assert str(tmp_path) not in ps, [line for line in ps.splitlines() if str(tmp_path) in line]
    cache = tmp_path / "casadi-c"
    assert not [p for p in cache.iterdir() if p.is_dir()]  # no scratch folder left
    assert [p.name for p in cache.glob("sweeps_*.so")]  # the fast build stays


def test_a_process_killed_by_sigterm_leaves_no_compiler_behind(tmp_path):
    """As above, but the child is stopped by SIGTERM (``kill``, ``timeout``) while its
    optimised build runs: Python's default SIGTERM skips atexit, and the compiler, in a
    session of its own, went on alone (it did: 9 GB for minutes after a killed run)."""
    child, env = _child("time.sleep(120)\n"), _env(tmp_path)
    proc = subprocess.Popen([sys.executable, "-c", child], env=env, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)
    try:
        assert proc.stdout.readline().strip() == "started", proc.stderr.read()
        time.sleep(1.0)
        ps = subprocess.run(["ps", "-eww", "-o", "args"], capture_output=True, text=True).stdout
        assert str(tmp_path) in ps  # the compiler runs (the oracle below can fail)
        proc.terminate()  # SIGTERM
        assert proc.wait(timeout=30) == -15  # it still ends by SIGTERM
    finally:
        if proc.poll() is None:
            proc.kill()
    time.sleep(1.0)
    ps = subprocess.run(["ps", "-eww", "-o", "args"], capture_output=True, text=True).stdout
    assert str(tmp_path) not in ps, [line for line in ps.splitlines() if str(tmp_path) in line]
    assert not [p for p in (tmp_path / "casadi-c").iterdir() if p.is_dir()]


def test_fast_only_uses_the_fast_build_and_starts_no_other(tmp_path, monkeypatch):
    """MUSCLESIM_BACKGROUND_BUILD=fast (the test session's setting): the fast build, no
    upgrade pending, no optimised library appears; an optimised one already built is used."""
    monkeypatch.setenv("MUSCLESIM_CACHE", str(tmp_path))
    monkeypatch.setenv("MUSCLESIM_BACKGROUND_BUILD", "fast")
    sh = _min_time_step()
    sw = StepSweeps(sh.map.step, nadj=2)
    assert sw.upgrade is None
    assert sw.library == StepSweeps(sh.map.step, nadj=2, flags=FAST_FLAGS).library
    compiled.wait_for_background_builds()
    assert [p.name for p in (tmp_path / "casadi-c").glob("sweeps_*.so")] == [sw.library.name]
    monkeypatch.setenv("MUSCLESIM_BACKGROUND_BUILD", "0")  # build the optimised one and wait
    best = StepSweeps(sh.map.step, nadj=2)
    monkeypatch.setenv("MUSCLESIM_BACKGROUND_BUILD", "fast")
    assert StepSweeps(sh.map.step, nadj=2).library == best.library != sw.library


def test_a_very_large_source_keeps_its_fast_build(tmp_path, monkeypatch):
    """A source over compiled.LARGE_SOURCE (here lowered to 100 characters) gets its -O0 build
    and no optimised one, even with background builds on; a smaller one gets both."""
    monkeypatch.setenv("MUSCLESIM_CACHE", str(tmp_path))
    monkeypatch.setenv("MUSCLESIM_BACKGROUND_BUILD", "1")
    monkeypatch.setattr(compiled, "LARGE_SOURCE", 100)
    big = "double f(double x) { return 2.0 * x; }\n" + "/* padding */\n" * 20
    lib, upgrade = compiled.build_staged(big, "large_source_test")
    assert lib.exists() and upgrade is None
    compiled.wait_for_background_builds()
    assert [p.name for p in (tmp_path / "casadi-c").glob("large_source_test_*.so")] == [lib.name]
    small = "double f(double x) { return 3.0 * x; }\n"
    lib2, upgrade2 = compiled.build_staged(small, "large_source_test")
    compiled.wait_for_background_builds()
    assert upgrade2 is not None and upgrade2.exists() and upgrade2 != lib2


def test_batched_function_swaps_in_its_optimised_build(tmp_path, monkeypatch):
    """BatchedFunction (multiple shooting's step Jacobians) builds like the sweeps: a quick
    -O0 library at once, the optimised one in the background, swapped in at the first call
    after it is in place, with the same numbers."""
    import casadi as ca

    from musclesim.native.batched import BatchedFunction

    monkeypatch.setenv("MUSCLESIM_CACHE", str(tmp_path))
    monkeypatch.setenv("MUSCLESIM_BACKGROUND_BUILD", "1")
    x = ca.SX.sym("x", 3)
    f = ca.Function("batch_probe", [x], [ca.jacobian(ca.vertcat(ca.sin(x[0]) * x[1],
                                                                 ca.exp(x[2]) - x[0]), x)])
    bf = BatchedFunction(f)
    assert bf.upgrade is not None and "O0" not in bf.upgrade.name
    X = np.random.default_rng(1).normal(size=(50, 3))
    first = bf(X)[0]
    compiled.wait_for_background_builds()
    second = bf(X)[0]
    assert bf.upgrade is None and bf.library.exists()
    assert np.array_equal(first, second)
    ref = np.array([np.asarray(f(xk)) for xk in X])
    np.testing.assert_allclose(second, ref, rtol=1e-15, atol=1e-15)
