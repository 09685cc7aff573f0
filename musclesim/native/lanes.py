"""SIMD lane kernels: one casadi SX Function evaluated on L independent inputs at once.

Batched finite differences integrate ~170 perturbed copies of the same fixed-step integrator
step. casadi's generated C is scalar: one evaluation per call. :func:`emit_lanes` writes the same
straight-line algorithm (the same operations in the same order, walked with casadi's instruction
API) with every work variable widened to a GCC vector of ``L`` doubles::

    w12 = (w3*w7);                                   /* one vmulpd zmm for L = 8 */
    { V t = w5, r; for (int l = 0; l < 8; ++l) r[l] = exp(t[l]); w9 = r; }

Arithmetic, comparisons and selects are vector expressions (one AVX-512 instruction per casadi
instruction for L = 8); <math.h> calls are element loops, which gcc turns into one call of
glibc's libmvec (``_ZGVeN8v_exp``, ...) when the functions are declared ``simd`` (always under
``-ffast-math``; without it :func:`simd_declarations` adds the declarations) and otherwise into
L scalar calls. The work variables are locals, so gcc keeps them in registers and spills the
rest to its own stack frame (``sz_w*L*8`` bytes: 28 kB for the jump step on 8 lanes).
:class:`LaneKernel` compiles the code into a cached shared library with a batch wrapper and
calls it from numpy.

Layout
------
``static void NAME(const double* const* arg, double* const* res, double* w)``:

* input ``i`` is ``arg[i]``, ``nnz_in(i)*L`` doubles, lane-interleaved: nonzero ``j`` of lane
  ``l`` is ``arg[i][j*L + l]``; a NULL ``arg[i]`` reads as zeros (as in casadi's C);
* output ``o`` is ``res[o]``, ``nnz_out(o)*L`` doubles, same layout; a NULL ``res[o]`` is skipped;
* no alignment is assumed anywhere;
* ``w`` is unused (may be NULL) with the default ``work="locals"``; with ``work="array"`` it is
  the work array of ``sz_w*L`` doubles (w[k*L + l] = work variable k of lane l), for callers
  with a small stack. Locals measured 1.6x faster (stores to ``w`` cannot be elided).
* L must be a power of two (GCC ``vector_size``). The function is ``static`` and defines its
  vector types at block scope: no helpers, macros or globals, so kernels with different names
  can be pasted into one C file. That file must ``#include <math.h>`` before them (the emitted
  text does not, so that it can be concatenated) and be compiled by gcc or clang (vector
  extensions); add :func:`simd_declarations` after the include to get libmvec without
  ``-ffast-math``. Do not link a shared library with ``-ffast-math`` on gcc < 13: it adds
  ``crtfastmath.o``, which sets flush-to-zero for the whole process on load;
  :class:`LaneKernel` compiles with the flags and links without them.

The exported wrapper of :class:`LaneKernel` is
``int NAME_batch(const double* const* arg, double* const* res, double* w, int nbatch)``: ``arg[i]``
and ``res[o]`` are *batch-major* C arrays of shape ``(nbatch, nnz)`` (row ``b`` = one
evaluation); it gathers ``ceil(nbatch/L)`` lane blocks into the interleaved layout, evaluates and
scatters back (a partial last block repeats its last row in the unused lanes, which are not
written back). Its ``w`` has :attr:`LaneKernel.sz_w` doubles.

Semantics
---------
Each operation is written as casadi's own generated C writes it (``casadi_sign`` =
``x<0 ? -1 : x>0 ? 1 : x``, IF_ELSE_ZERO = ``c ? x : 0``, SQ = ``x*x``, TWICE = ``2.*x``, INV =
``1./x``, CONSTPOW = ``pow``, LT = ``x<y`` as 0/1, ...; conditionals as bit selects) except
FMIN/FMAX, written as the x86-64 glibc ``fmin``/``fmax`` compute them (``x<y || y!=y ? x : y``)
so that they vectorise. Not supported (ValueError naming the op): ERFINV, LOGSUMEXP and every
MX-only operation (calls that do not expand, solvers, ...).

Flags and accuracy (jump step ``liftoff_step``: 12 458 instructions, sz_w 433; ns per
trajectory-step, best of 5 C loops of 20 000 lane-steps over 64 inputs, no Python in the
timing; Xeon with AVX-512, gcc 12, glibc 2.36, a shared 2-core machine, so ±10 %)::

    flags                                        ns/trajectory-step       compile  max diff vs
                                                  L=8     L=16    L=32     (L=8)    casadi (*)
    casadi scalar C, -O2 (compile_function)      2890                       1.3 s   -
    casadi scalar C, -O3 -march=native           2850                       1.3 s   1.3e-13
    lanes, -O2 (SSE2 halves of the vectors)      4850                        11 s   0 (bitwise)
    lanes, -O3 -march=native (256-bit, FMA)      1850                       6.7 s   1.3e-13
    EXACT_FLAGS, glibc scalar math               1590     1760              4.9 s   0 (bitwise)
    EXACT_FLAGS + vector_math (libmvec)           530      980     920      2.7 s   1.5e-13
    FAST_FLAGS = DEFAULT_FLAGS (-ffast-math)      390      820     780      3.0 s   8.5e-14

    (*) max |lane - casadi| / max |casadi| over a batch of 64 perturbed inputs, per output.

  The default is 7.4x faster per trajectory-step than casadi's scalar C (5.5x with exact
  arithmetic and libmvec, 1.8x bitwise exact); 8 lanes is the best block size (16 and 32 spill
  more and leave L1), work vectors as an array instead of locals cost 1.6x.

* ``EXACT_FLAGS`` (``vector_math=False``): every lane bitwise equal to casadi's scalar C
  (``-O2``) and to the casadi VM: the same operations in the same order, ``-ffp-contract=off``
  (no FMA), no reassociation, glibc's scalar transcendental functions called lane by lane.
* ``EXACT_FLAGS`` + ``vector_math=True``: exact arithmetic, libmvec exp/sin/cos/sinh/cosh (a few
  ulp from glibc's scalar ones instead of < 1 ulp).
* ``DEFAULT_FLAGS`` = ``FAST_FLAGS`` (``-ffast-math``, libmvec, reassociation, reciprocals of
  shared divisors, FMA): the fastest. Against casadi on the jump step the largest difference is
  8.5e-14 of the magnitude of each output (max |ref| over the batch of that output; values
  that happen to cross zero are relatively worse, ~4e-10 elementwise), and NaN/Inf semantics
  are not kept (FMIN/FMAX with NaN, ``c ? x : 0`` with NaN c).
"""

from __future__ import annotations

import ctypes
import logging
import math
import os
import platform
import time
from pathlib import Path
from typing import Any

import numpy as np

from .compiled import build_library, compilation_enabled, cpu_key

log = logging.getLogger("musclesim.native.lanes")

def machine_lanes(cpu_flags: str | None = None) -> int:
    """Doubles in the CPU's widest SIMD vector, the lane count the kernels are fastest with:
    8 with AVX-512 (``avx512f``), 4 with AVX2/AVX (256-bit), 2 otherwise (SSE2, NEON).
    ``cpu_flags``: the ``flags`` line of /proc/cpuinfo (default: this machine's).

    Measured on the jump's lane forward differences (169 perturbations, 4200 steps, one
    thread, AMD EPYC with AVX-512): 8 lanes of AVX-512 code 41 ms; AVX2 code (-march=znver2)
    on the same core 103 ms with 8 lanes (each lane vector two 256-bit registers: twice the
    register pressure) and 60 ms with 4. So an AVX2 machine runs 4 lanes, not 8."""
    if cpu_flags is None:
        try:
            lines = Path("/proc/cpuinfo").read_text().splitlines()
            cpu_flags = next((ln for ln in lines if ln.startswith(("flags", "Features"))), "")
        except OSError:
            cpu_flags = ""
    words = set(cpu_flags.replace(":", " ").split())
    if "avx512f" in words:
        return 8
    if "avx2" in words or "avx" in words:
        return 4
    return 2


# gcc's -march=native on AVX-512 Xeons prefers 256-bit vectors; 512 measured 1.25x faster.
_WIDE: tuple[str, ...] = (("-mprefer-vector-width=512",)
                          if platform.machine() in ("x86_64", "AMD64") else ())
#: Bitwise equal to casadi's scalar C (no FMA, no reassociation); vectorised arithmetic.
EXACT_FLAGS: tuple[str, ...] = ("-O3", "-march=native", *_WIDE, "-ffp-contract=off",
                                "-fno-math-errno", "-fno-trapping-math")
#: -ffast-math: libmvec transcendental functions, reassociation, FMA.
FAST_FLAGS: tuple[str, ...] = ("-O3", "-march=native", *_WIDE, "-ffast-math")
#: The fastest measured (see the module docstring for what it costs in accuracy).
DEFAULT_FLAGS: tuple[str, ...] = FAST_FLAGS

# Lane expressions per op on GCC vector types (V: L doubles, M: L 64-bit integers; a vector
# comparison yields an M mask of 0/-1), in terms of x (first argument) and y (second). They
# compute exactly what casadi's generated C computes per element (casadi_math<T>::print), with
# the conditionals written as bit selects; see the module docstring for FMIN/FMAX.
_ONE = "0x3FF0000000000000LL"  # bits of 1.0
_MONE = "(-0x4010000000000000LL)"  # bits of -1.0 (0xBFF0000000000000 as signed)
_ABS = "0x7FFFFFFFFFFFFFFFLL"
_VEC1: dict[str, str] = {
    "OP_ASSIGN": "{x}",
    "OP_NEG": "(-{x})",
    "OP_SQ": "({x}*{x})",
    "OP_TWICE": "(2.*{x})",
    "OP_INV": "(1./{x})",
    "OP_NOT": f"(V)(({{x}}==0) & {_ONE})",
    "OP_FABS": f"(V)((M){{x}} & {_ABS})",
    "OP_SIGN": (f"(V)((({{x}}<0) & {_MONE}) | (({{x}}>0) & {_ONE})"
                " | (~(({x}<0) | ({x}>0)) & (M){x}))"),
}
_VEC2: dict[str, str] = {
    "OP_ADD": "({x}+{y})",
    "OP_SUB": "({x}-{y})",
    "OP_MUL": "({x}*{y})",
    "OP_DIV": "({x}/{y})",
    "OP_LT": f"(V)(({{x}}<{{y}}) & {_ONE})",
    "OP_LE": f"(V)(({{x}}<={{y}}) & {_ONE})",
    "OP_EQ": f"(V)(({{x}}=={{y}}) & {_ONE})",
    "OP_NE": f"(V)(({{x}}!={{y}}) & {_ONE})",
    "OP_AND": f"(V)((({{x}}!=0) & ({{y}}!=0)) & {_ONE})",
    "OP_OR": f"(V)((({{x}}!=0) | ({{y}}!=0)) & {_ONE})",
    "OP_COPYSIGN": f"(V)(((M){{x}} & {_ABS}) | ((M){{y}} & ~{_ABS}))",
    "OP_IF_ELSE_ZERO": "(V)((M){y} & ({x}!=0))",
    # glibc x86-64 fmin/fmax: minsd/maxsd (x<y ? x : y) unless y is NaN
    "OP_FMIN": "(V)(((M){x} & (({x}<{y}) | ({y}!={y}))) | ((M){y} & ~(({x}<{y}) | ({y}!={y}))))",
    "OP_FMAX": "(V)(((M){x} & (({x}>{y}) | ({y}!={y}))) | ((M){y} & ~(({x}>{y}) | ({y}!={y}))))",
}
# Element-wise calls of <math.h> functions.
_CALL1: dict[str, str] = {
    "OP_EXP": "exp", "OP_LOG": "log", "OP_SQRT": "sqrt", "OP_SIN": "sin", "OP_COS": "cos",
    "OP_TAN": "tan", "OP_ASIN": "asin", "OP_ACOS": "acos", "OP_ATAN": "atan",
    "OP_FLOOR": "floor", "OP_CEIL": "ceil", "OP_ERF": "erf", "OP_SINH": "sinh",
    "OP_COSH": "cosh", "OP_TANH": "tanh", "OP_ASINH": "asinh", "OP_ACOSH": "acosh",
    "OP_ATANH": "atanh", "OP_LOG1P": "log1p", "OP_EXPM1": "expm1",
}
_CALL2: dict[str, str] = {
    "OP_POW": "pow", "OP_CONSTPOW": "pow", "OP_FMOD": "fmod", "OP_ATAN2": "atan2",
    "OP_HYPOT": "hypot", "OP_REMAINDER": "remainder",
}


def _op_names() -> dict[int, str]:
    import casadi as ca

    return {getattr(ca, n): n for n in dir(ca) if n.startswith("OP_")}


def supported_ops() -> list[str]:
    """Names (``OP_...``) of the casadi operations :func:`emit_lanes` can translate."""
    return sorted([*_VEC1, *_VEC2, *_CALL1, *_CALL2, "OP_CONST", "OP_INPUT", "OP_OUTPUT"])


def _c_double(v: float) -> str:
    """Exact C99 literal of a double (hexadecimal float; INFINITY/NAN from math.h)."""
    if math.isnan(v):
        return "NAN"
    if math.isinf(v):
        return "INFINITY" if v > 0 else "(-INFINITY)"
    return f"({v.hex()})" if v < 0 or str(v) == "-0.0" else v.hex()


def _as_sx(fn: Any) -> Any:
    if fn.is_a("SXFunction"):
        return fn
    try:
        sx = fn.expand()
    except Exception as exc:  # noqa: BLE001 - casadi raises RuntimeError with its own text
        msg = str(exc).strip().splitlines()
        raise ValueError(f"emit_lanes needs an SX Function; {fn.name()!r} cannot be expanded "
                         f"({msg[-1] if msg else type(exc).__name__})") from exc
    if not sx.is_a("SXFunction"):
        raise ValueError(f"emit_lanes needs an SX Function; {fn.name()!r} did not expand to one")
    return sx


def _glibc_at_least(major: int, minor: int) -> bool:
    try:
        ver = os.confstr("CS_GNU_LIBC_VERSION") or ""
        a, b = ver.split()[-1].split(".")[:2]
        return (int(a), int(b)) >= (major, minor)
    except (ValueError, OSError, IndexError):
        return False


def simd_declarations() -> str:
    """C redeclarations of the <math.h> functions libmvec vectorises, marked ``simd``.

    Put them after ``#include <math.h>``: gcc then vectorises the element loops of
    :func:`emit_lanes` into libmvec calls (``_ZGVeN8v_exp`` for AVX-512, ...) without
    ``-ffast-math`` (needs ``-fno-math-errno``; link with ``-lm``). Only functions the running
    glibc exports are declared (exp/log/sin/cos/pow since 2.22, the rest since 2.35).
    """
    if platform.system() != "Linux" or platform.machine() not in ("x86_64", "AMD64"):
        return ""
    if not _glibc_at_least(2, 22):
        return ""
    one = ["exp", "log", "sin", "cos"]
    two = ["pow"]
    if _glibc_at_least(2, 35):
        one += ["tan", "asin", "acos", "atan", "sinh", "cosh", "tanh", "asinh", "acosh",
                "atanh", "erf", "log1p", "expm1"]
        two += ["atan2", "hypot"]
    simd = '__attribute__((__simd__("notinbranch")))'
    return "".join([f"double {f}(double) {simd};\n" for f in one]
                   + [f"double {f}(double, double) {simd};\n" for f in two])


def emit_lanes(fn: Any, name: str, lanes: int = 8, *, work: str = "locals") -> str:
    """C source of ``static void NAME(arg, res, w)`` evaluating ``fn`` on ``lanes`` lanes.

    Parameters
    ----------
    fn : casadi.Function; an MX Function is expanded first (ValueError if it cannot be)
    name : C identifier of the emitted function
    lanes : number of lanes L, a power of two (8 = one AVX-512 register of doubles)
    work : ``"locals"`` (work vectors are local variables; ``w`` unused, may be NULL) or
        ``"array"`` (``w`` holds ``sz_w*L`` doubles)

    Returns the function definition only (no ``#include``: the including file must include
    ``<math.h>`` first). Layout of ``arg`` and ``res``: see the module docstring. Raises
    ValueError for an operation without a lane translation (the message names it).
    """
    if not name.isidentifier():
        raise ValueError(f"not a C identifier: {name!r}")
    if lanes < 1 or lanes & (lanes - 1):
        raise ValueError(f"lanes must be a power of two (GCC vector types), got {lanes}")
    if work not in ("locals", "array"):
        raise ValueError(f"work must be 'locals' or 'array', got {work!r}")
    fn = _as_sx(fn)
    names = _op_names()
    L = lanes
    n_in, n_out, nw = fn.n_in(), fn.n_out(), fn.sz_w()
    lines = [
        f"/* {fn.name()} on {L} lanes: {fn.n_instructions()} instructions, "
        f"{nw} work vectors */",
        f"static void {name}(const double* const* arg, double* const* res, double* w_) {{",
        f"  typedef double V __attribute__((vector_size({8 * L}), aligned(8)));",
        f"  typedef long long M __attribute__((vector_size({8 * L}), aligned(8)));",
        "  const V vz = {0};",
    ]
    if work == "array":
        lines.append("  V* __restrict w = (V*) w_;")
    else:
        lines.append("  (void) w_;")
        lines += [f"  V {', '.join(f'w{k}' for k in range(j, min(j + 16, nw)))};"
                  for j in range(0, nw, 16)]
    lines += [f"  const double* __restrict a{i} = arg[{i}];" for i in range(n_in)]
    lines += [f"  double* __restrict r{o} = res[{o}];" for o in range(n_out)]

    def W(k: int) -> str:
        return f"w[{k}]" if work == "array" else f"w{k}"

    def call(dst: int, f: str, *args: int) -> str:
        tu = ("t", "u")[:len(args)]
        decl = ", ".join(f"{v} = {W(k)}" for v, k in zip(tu, args, strict=True))
        a = ",".join(f"{v}[l]" for v in tu)
        return (f"  {{ V {decl}, r; for (int l = 0; l < {L}; ++l) r[l] = {f}({a}); "
                f"{W(dst)} = r; }}")

    unsupported: set[str] = set()
    for k in range(fn.n_instructions()):
        op = names.get(fn.instruction_id(k), f"op#{fn.instruction_id(k)}")
        ins, outs = fn.instruction_input(k), fn.instruction_output(k)
        if op == "OP_INPUT":
            i, j = ins
            lines.append(f"  {W(outs[0])} = a{i} ? *(const V*)(a{i}+{j * L}) : vz;")
        elif op == "OP_OUTPUT":
            o, j = outs
            lines.append(f"  if (r{o}) *(V*)(r{o}+{j * L}) = {W(ins[0])};")
        elif op == "OP_CONST":
            c = _c_double(fn.instruction_constant(k))
            lines.append(f"  {W(outs[0])} = (V){{{', '.join([c] * L)}}};")
        elif op in _VEC1:
            lines.append(f"  {W(outs[0])} = {_VEC1[op].format(x=W(ins[0]))};")
        elif op in _VEC2:
            expr = _VEC2[op].format(x=W(ins[0]), y=W(ins[1]))
            lines.append(f"  {W(outs[0])} = {expr};")
        elif op in _CALL1:
            lines.append(call(outs[0], _CALL1[op], ins[0]))
        elif op in _CALL2:
            lines.append(call(outs[0], _CALL2[op], ins[0], ins[1]))
        else:
            unsupported.add(op)
    if unsupported:
        raise ValueError(f"emit_lanes: unsupported casadi operation(s) in {fn.name()!r}: "
                         f"{', '.join(sorted(unsupported))}")
    lines.append("}")
    return "\n".join(lines) + "\n"


def _batch_wrapper(fn: Any, inner: str, name: str, lanes: int, work_array: bool) -> str:
    """Exported ``int NAME_batch(arg, res, w, nbatch)`` over batch-major arrays (calls inner)."""
    L = lanes
    nin = [fn.nnz_in(i) for i in range(fn.n_in())]
    nout = [fn.nnz_out(o) for o in range(fn.n_out())]
    sz = fn.sz_w() * L if work_array else 0
    out = [
        f"int {name}_batch(const double* const* arg, double* const* res, double* w,"
        " int nbatch) {",
        f"  const double* la[{max(len(nin), 1)}];",
        f"  double* lr[{max(len(nout), 1)}];",
        "  double* p;",
    ]
    off = sz
    for i, n in enumerate(nin):
        out.append(f"  la[{i}] = arg[{i}] ? w + {off} : 0;")
        off += n * L
    for o, n in enumerate(nout):
        out.append(f"  lr[{o}] = res[{o}] ? w + {off} : 0;")
        off += n * L
    out.append(f"  for (int b0 = 0; b0 < nbatch; b0 += {L}) {{")
    out.append(f"    int nl = nbatch - b0 < {L} ? nbatch - b0 : {L};")
    for i, n in enumerate(nin):
        out += [
            f"    if (arg[{i}]) {{",
            f"      p = (double*) la[{i}];",
            f"      for (int l = 0; l < {L}; ++l) {{",
            f"        const double* src = arg[{i}] + (long)(b0 + (l < nl ? l : nl - 1)) * {n};",
            f"        for (int j = 0; j < {n}; ++j) p[j*{L}+l] = src[j];",
            "      }",
            "    }",
        ]
    out.append(f"    {inner}(la, lr, w);")
    for o, n in enumerate(nout):
        out += [
            f"    if (res[{o}]) {{",
            "      for (int l = 0; l < nl; ++l) {",
            f"        double* dst = res[{o}] + (long)(b0 + l) * {n};",
            f"        for (int j = 0; j < {n}; ++j) dst[j] = lr[{o}][j*{L}+l];",
            "      }",
            "    }",
        ]
    out += ["  }", "  return 0;", "}"]
    return "\n".join(out) + "\n"


def lane_library_source(fn: Any, name: str, lanes: int = 8, *, vector_math: bool = True,
                        work: str = "locals") -> str:
    """Complete C file: ``<math.h>``, optional :func:`simd_declarations`, the lane function
    ``NAME_lanes`` and the exported ``NAME_batch``."""
    fn = _as_sx(fn)
    head = "#include <math.h>\n" + (simd_declarations() if vector_math else "") + "\n"
    return (head + emit_lanes(fn, f"{name}_lanes", lanes, work=work) + "\n"
            + _batch_wrapper(fn, f"{name}_lanes", name, lanes, work == "array"))


class LaneKernel:
    """A casadi Function compiled as a SIMD lane kernel, callable on numpy batches.

    Parameters
    ----------
    fn : casadi.Function (SX, or MX that expands)
    lanes : lanes per block L (power of two; 8 = one AVX-512 register, the fastest measured)
    flags : compiler flags for the compilation (part of the cache key); the link step does not
        see them (no ``crtfastmath.o``)
    vector_math : add :func:`simd_declarations` (libmvec also without ``-ffast-math``)
    work : see :func:`emit_lanes`

    ``kernel(*inputs)`` takes arrays of shape ``(B, nnz_in(i))`` (a 1-D array of length
    ``nnz_in(i)`` is used for every row of the batch, ``None`` means zeros) and returns a list
    of arrays of shape ``(B, nnz_out(o))``. The library is cached in
    :func:`musclesim.native.compiled.cache_dir` under a hash of the source, compiler, flags, casadi
    version and (for ``-march=native``) the CPU model and flags. Not thread-safe (one work
    array per kernel).
    """

    def __init__(self, fn: Any, lanes: int = 8, flags: tuple[str, ...] = DEFAULT_FLAGS, *,
                 vector_math: bool = True, work: str = "locals") -> None:
        import casadi as ca

        if not compilation_enabled():
            raise RuntimeError("LaneKernel needs a C compiler (none found, or "
                               "MUSCLESIM_COMPILE=0)")
        self.fn = _as_sx(fn)
        self.lanes = int(lanes)
        self.flags = tuple(flags)
        self.name = "".join(c if c.isalnum() else "_" for c in self.fn.name())
        self.nnz_in = [self.fn.nnz_in(i) for i in range(self.fn.n_in())]
        self.nnz_out = [self.fn.nnz_out(o) for o in range(self.fn.n_out())]
        #: doubles of work space of NAME_batch
        self.sz_w = ((self.fn.sz_w() if work == "array" else 0) + sum(self.nnz_in)
                     + sum(self.nnz_out)) * self.lanes
        src = lane_library_source(self.fn, self.name, self.lanes, vector_math=vector_math,
                                  work=work)
        extra = ca.__version__ + (cpu_key() if any("native" in f for f in self.flags) else "")
        t0 = time.perf_counter()
        # compiled with the flags, linked without them (no crtfastmath.o: see the module doc)
        lib = build_library([(src, self.flags)], f"{self.name}_lanes{self.lanes}",
                            key_extra=extra)
        #: seconds spent building or finding the library in this process (~0 when cached)
        self.compile_seconds = time.perf_counter() - t0
        self.path = lib
        self._lib = ctypes.CDLL(str(lib))
        self._batch = getattr(self._lib, f"{self.name}_batch")
        self._batch.restype = ctypes.c_int
        self._batch.argtypes = [ctypes.c_void_p, ctypes.c_void_p, ctypes.c_void_p, ctypes.c_int]
        self._w = np.empty(max(self.sz_w, 1))

    def __call__(self, *inputs: Any) -> list[np.ndarray]:
        """Evaluate on a batch: ``inputs[i]`` of shape (B, nnz_in(i)); see the class docstring."""
        if len(inputs) != len(self.nnz_in):
            raise ValueError(f"{self.name}: expected {len(self.nnz_in)} inputs, "
                             f"got {len(inputs)}")
        rows = {np.shape(x)[0] for x in inputs if x is not None and np.ndim(x) == 2}
        if len(rows) > 1:
            raise ValueError(f"{self.name}: inputs disagree on the batch size: {sorted(rows)}")
        B = rows.pop() if rows else 1
        arrs: list[np.ndarray | None] = []
        for i, x in enumerate(inputs):
            if x is None:
                arrs.append(None)
                continue
            a = np.asarray(x, dtype=float)
            if a.ndim == 1:
                a = np.broadcast_to(a, (B, a.size))
            if a.shape != (B, self.nnz_in[i]):
                raise ValueError(f"{self.name}: input {i} has shape {a.shape}, expected "
                                 f"({B}, {self.nnz_in[i]})")
            arrs.append(np.ascontiguousarray(a))
        outs = [np.empty((B, n)) for n in self.nnz_out]
        arg = (ctypes.c_void_p * max(len(arrs), 1))(
            *[None if a is None else a.ctypes.data for a in arrs])
        res = (ctypes.c_void_p * max(len(outs), 1))(*[o.ctypes.data for o in outs])
        if B > 0:
            self._batch(ctypes.cast(arg, ctypes.c_void_p), ctypes.cast(res, ctypes.c_void_p),
                        self._w.ctypes.data, B)
        return outs
