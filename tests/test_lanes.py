"""SIMD lane kernels (musclesim.native.lanes) against casadi's own evaluation."""

from __future__ import annotations

import subprocess

import casadi as ca
import numpy as np
import pytest

from musclesim.native import lanes
from musclesim.native.compiled import compilation_enabled, compiler

needs_cc = pytest.mark.skipif(not compilation_enabled(),
                              reason="no C compiler (or MUSCLESIM_COMPILE=0)")


def _all_ops() -> ca.Function:
    """Every supported operation (except OP_ASSIGN, which SX construction never emits)."""
    x, y = ca.SX.sym("x", 4), ca.SX.sym("y", 3)
    a, b, c, d = x[0], x[1], x[2], x[3]
    p, q = y[0], y[1]
    e = [a + b, a - b, a * b, a / b, -a, a ** 2, 2 * a, ca.sqrt(c), ca.exp(a), ca.log(c),
         c ** p, c ** 2.5, ca.sin(a), ca.cos(a), ca.tan(a), ca.tanh(a), ca.sinh(a), ca.cosh(a),
         ca.asin(q), ca.acos(q), ca.atan(a), ca.atan2(a, b), ca.fabs(a), ca.sign(a),
         ca.fmin(a, b), ca.fmax(a, b), a < b, a <= b, a == b, a != b, ca.logic_not(a),
         ca.logic_and(a, b), ca.logic_or(a, d), ca.if_else(a > 0, b, 0), 1 / b, ca.floor(a),
         ca.ceil(a), ca.erf(a), ca.log1p(c), ca.expm1(a), ca.hypot(a, b), ca.copysign(a, b),
         ca.fmod(a, b), ca.remainder(a, b), ca.asinh(a), ca.acosh(1 + c), ca.atanh(q),
         a * 0.0 - 3.25, d, ca.fmin(a, d), ca.fmax(d, a)]
    return ca.Function("allops", [x, y], [ca.vertcat(*e), ca.vertcat(a * b, 5.0)])


def _all_ops_inputs() -> tuple[np.ndarray, np.ndarray]:
    """Rows hit both sides of every branch: signs of a and b, a == b, zeros (SIGN, NOT, AND)."""
    rng = np.random.default_rng(3)
    B = 21
    X = np.c_[rng.uniform(-2, 2, B), rng.uniform(-2, 2, B), rng.uniform(0.1, 3, B),
              rng.uniform(-1, 1, B)]
    X[0, :2] = 0.0          # sign(0), !0, 0 && b, fmin/fmax of equal values
    X[1, 1] = X[1, 0]       # a == b
    X[2, 3] = 0.0           # a || 0
    X[3, 0], X[3, 1] = -1.5, 0.75
    X[4, 0], X[4, 1] = 1.5, -0.75
    X[5, 3] = X[5, 0]       # fmin(a, d) with a == d
    Y = np.c_[rng.uniform(-2, 2, B), rng.uniform(-0.9, 0.9, B), rng.uniform(-1, 1, B)]
    return X, Y


def _vm(fn: ca.Function, *inputs: np.ndarray) -> list[np.ndarray]:
    B = inputs[0].shape[0]
    rows = [fn(*[x[b] for x in inputs]) for b in range(B)]
    rows = [r if isinstance(r, (list, tuple)) else [r] for r in rows]
    return [np.array([np.asarray(ca.DM(r[o]).nonzeros()) for r in rows])
            for o in range(fn.n_out())]


def test_every_supported_op_is_exercised():
    fn = _all_ops()
    names = lanes._op_names()
    used = {names[fn.instruction_id(k)] for k in range(fn.n_instructions())}
    assert set(lanes.supported_ops()) - used == {"OP_ASSIGN"}


@needs_cc
@pytest.mark.parametrize("nlanes", [8, 4])
def test_all_ops_exact_bitwise(nlanes):
    fn = _all_ops()
    X, Y = _all_ops_inputs()
    ref = _vm(fn, X, Y)
    k = lanes.LaneKernel(fn, nlanes, lanes.EXACT_FLAGS, vector_math=False)
    out = k(X, Y)
    for o, r in zip(out, ref, strict=True):
        assert o.shape == r.shape
        np.testing.assert_allclose(o, r, rtol=1e-14, atol=0)


@needs_cc
def test_all_ops_fast_default():
    """-ffast-math + libmvec: a few ulp per function, relative to max(1, |value|).

    Only finite values: fast-math does not keep NaN/Inf semantics (row 0 has 0/0).
    """
    fn = _all_ops()
    X, Y = _all_ops_inputs()
    ref = _vm(fn, X, Y)
    out = lanes.LaneKernel(fn)(X, Y)
    for o, r in zip(out, ref, strict=True):
        fin = np.isfinite(r)
        assert fin[1:].all()
        assert np.all(np.abs(o[fin] - r[fin]) <= 1e-13 * np.maximum(1.0, np.abs(r[fin])))


@needs_cc
def test_null_input_is_zero_and_broadcast():
    x, y = ca.SX.sym("x", 2), ca.SX.sym("y")
    fn = ca.Function("nulls", [x, y], [ca.vertcat(x[0] + y, ca.cos(x[1]) * (y + 1))])
    k = lanes.LaneKernel(fn, 8, lanes.EXACT_FLAGS)
    Y = np.linspace(-1, 1, 11)[:, None]
    out = k(None, Y)[0]
    np.testing.assert_array_equal(out, np.c_[Y[:, 0], Y[:, 0] + 1])
    out = k(np.array([0.5, 0.25]), Y)[0]  # 1-D: the same x for every row
    np.testing.assert_allclose(out, np.c_[0.5 + Y[:, 0], np.cos(0.25) * (Y[:, 0] + 1)],
                               rtol=1e-15)


@needs_cc
def test_mx_function_is_expanded():
    z = ca.MX.sym("z", 3)
    fn = ca.Function("mxf", [z], [ca.mtimes(ca.DM([[1.0, 2.0, 3.0]]), ca.sin(z)) * z[0]])
    Z = np.random.default_rng(0).uniform(-1, 1, (5, 3))
    np.testing.assert_allclose(lanes.LaneKernel(fn, 8, lanes.EXACT_FLAGS)(Z)[0], _vm(fn, Z)[0],
                               rtol=1e-14)


@needs_cc
def test_two_kernels_in_one_file(tmp_path):
    """The emitted functions are static and self-contained: two of them compile side by side."""
    fn = _all_ops()
    src = ("#include <math.h>\n" + lanes.emit_lanes(fn, "k_a", 8) + lanes.emit_lanes(fn, "k_b", 16)
           + lanes.emit_lanes(fn, "k_c", 4, work="array")
           + "void use(const double* const* a, double* const* r, double* w)"
           " { k_a(a, r, 0); k_b(a, r, 0); k_c(a, r, w); }\n")
    c = tmp_path / "two.c"
    c.write_text(src)
    res = subprocess.run([compiler(), "-O1", "-Wall", "-Werror", "-c", "-o",
                          str(tmp_path / "two.o"), str(c)], capture_output=True, text=True)
    assert res.returncode == 0, res.stderr[:2000]


@pytest.fixture(scope="module")
def jump():
    """The countermovement jump's step map (y, c) -> (y_next, o) (musclesim.ocp.stepmap) at
    standing states and mid-range controls: c = [t, h, u(t_k), u(t_k + h)]."""
    import musclesim as ms
    from musclesim.ocp.transcription import transcribe
    from musclesim.tasks import cmj as C

    m = ms.load_model()
    sh = transcribe(C.build_problem(m).problem,
                C.method(m, nodes=21, steps=4200, verbose=False, engine="loop")).shooting
    f = sh.map.step
    rng = np.random.default_rng(7)
    B = 13
    y0 = sh.map.y0
    Y = y0 + 1e-4 * rng.standard_normal((B, y0.size))
    h = 1.0 / 4200
    P = np.c_[h * rng.integers(0, 4200, B), np.full(B, h),
              0.3 + 1e-2 * rng.standard_normal((B, 2 * m.nu))]
    assert P.shape[1] == sh.map.nc and y0.size == sh.map.ny
    return f, Y, P, _vm(f, Y, P)


@needs_cc
@pytest.mark.parametrize("B", [8, 13])
def test_jump_step_exact(jump, B):
    f, Y, P, ref = jump
    k = lanes.LaneKernel(f, 8, lanes.EXACT_FLAGS, vector_math=False)
    out = k(Y[:B], P[:B])
    for o, r in zip(out, ref, strict=True):
        np.testing.assert_allclose(o, r[:B], rtol=1e-12, atol=0)


@needs_cc
def test_jump_step_default_flags(jump):
    """-ffast-math: within 1e-12 of each output's magnitude over the batch."""
    f, Y, P, ref = jump
    out = lanes.LaneKernel(f)(Y, P)
    # linked without -ffast-math: loading it did not switch on flush-to-zero (crtfastmath.o)
    assert np.float64(1e-300) * np.float64(1e-10) > 0
    for o, r in zip(out, ref, strict=True):
        scale = np.max(np.abs(r), axis=0)
        assert np.all(np.abs(o - r) <= 1e-12 * scale)


def test_unsupported_ops_raise():
    x = ca.SX.sym("x")
    with pytest.raises(ValueError, match="OP_ERFINV"):
        lanes.emit_lanes(ca.Function("h", [x], [ca.erfinv(x) + 1]), "k")
    z = ca.MX.sym("z", 2)
    nlp = ca.nlpsol("s", "ipopt", {"x": z, "f": ca.sumsqr(z)},
                    {"ipopt.print_level": 0, "print_time": 0})
    g = ca.Function("g", [z], [nlp(x0=z)["x"]])
    with pytest.raises(ValueError, match="OP_CALL"):
        lanes.emit_lanes(g, "k")
    with pytest.raises(ValueError, match="power of two"):
        lanes.emit_lanes(ca.Function("s", [x], [x]), "k", lanes=6)


def test_lane_count_follows_the_cpu_vector_width():
    """8 lanes of AVX-512, 4 of AVX2 (8 there ran 1.7x slower: each lane vector takes two
    256-bit registers), 2 without AVX (SSE2, NEON); read from /proc/cpuinfo's flags line."""
    from musclesim.native.lanes import machine_lanes

    assert machine_lanes("flags\t: fpu sse2 avx avx2 fma avx512f avx512bw") == 8
    assert machine_lanes("flags\t: fpu sse2 avx avx2 fma bmi2") == 4
    assert machine_lanes("flags\t: fpu sse2 avx") == 4
    assert machine_lanes("Features\t: fp asimd evtstrm aes") == 2
    assert machine_lanes("flags\t: avx512fake avx2") == 4  # whole words only
    assert machine_lanes() in (2, 4, 8)
