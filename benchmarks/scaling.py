"""Scaling with model size: time per rhs and per exact gradient vs links and muscles (issue 5.6).

    python benchmarks/scaling.py --out results/scaling      # table, scaling.json, scaling.png
    python benchmarks/scaling.py --quick --out /tmp/s       # 2 repeats, 200 steps
    python benchmarks/scaling.py --native --out DIR         # + the C sweeps (compiles 9 models)

Generated planar chains (:mod:`musclesim.tasks.generated`) of 4, 8 and 14 revolute-y links with
8, 24 and 48 muscles (every combination), loaded with ``musclesim.load_model`` from the written
URDF / CSV / TOML. For each model:

* time per ẋ = f(x, u): Pinocchio ``Model.rhs`` (one Python call) and the casadi twin, both per
  Python call (``rhs_numpy``) and per evaluation inside casadi (``rhs.map(1000)``: no Python);
* the jump-like shooting problem of :func:`~musclesim.tasks.generated.chain_problem` (21 nodes
  per muscle + t_f, Rosenbrock-W, integral path constraint) on the casadi VM: one evaluation and
  one exact (AD) gradient, from the initial state a = a_min, isometric tendon forces.

Timings are medians of repeats; the machine's load average is printed with them. The slope of
log(time) against log(muscles) at fixed links is the growth exponent (1 = proportional); the
affine fit time = a + b · muscles separates the skeleton's fixed cost a from the cost b per muscle.
"""

from __future__ import annotations

import argparse
import json
import os
import tempfile
import time
from pathlib import Path

import numpy as np
from bench_model import table, time_per_call

import musclesim as ms
from musclesim.ocp import ParameterOptimization
from musclesim.ocp.transcription import transcribe
from musclesim.tasks.cmj import rosenbrock_scheme
from musclesim.tasks.generated import chain_initial_state, chain_problem, write_chain_model

LINKS = (4, 8, 14)
MUSCLES = (8, 24, 48)


def _median_time(fn, repeat: int) -> float:
    from run import median_time  # benchmarks/run.py (this folder is on sys.path as a script)

    return median_time(fn, repeat)


def measure(n_links: int, n_muscles: int, *, steps: int, repeat: int, workdir: Path,
            native: bool = False) -> dict:
    """All figures of one generated model."""
    toml = write_chain_model(workdir / f"chain{n_links}x{n_muscles}", n_links, n_muscles)
    model = ms.load_model(toml)
    S = model.symbolic
    x0 = chain_initial_state(model)
    u = np.full(model.nu, 0.05)
    number = 200 if repeat > 2 else 50
    t_pin = time_per_call(lambda: model.rhs(0.0, x0, u), repeat=repeat, number=number)
    t_sym = time_per_call(lambda: S.rhs_numpy(0.0, x0, u), repeat=repeat, number=number)
    B = 1000
    rhs_map = S.rhs.map(B)
    Xb, Ub = np.repeat(x0[:, None], B, axis=1), np.repeat(u[:, None], B, axis=1)
    t_vm = _median_time(lambda: rhs_map(Xb, Ub), repeat) / B
    problem = chain_problem(model, x0, tf_guess=0.2)
    method = ParameterOptimization(nodes=21, steps=steps, scheme=rosenbrock_scheme(model),
                                   gradient="exact", path_constraints="integral",
                                   scaling=False, verbose=False)
    t0 = time.perf_counter()
    _t = transcribe(problem, method)
    tr, sh = _t.layout, _t.shooting
    z = np.r_[np.full(tr.nz - 1, 0.05), 0.2]
    J, c, _, _ = sh.exact(z)  # builds the derivative graph
    t_build = time.perf_counter() - t0
    t_eval = _median_time(lambda: sh.evaluate(z[None, :]), repeat)
    t_grad = _median_time(lambda: sh.exact(z), max(1, repeat // 2))
    nat = _native(sh, tr, z, steps, repeat) if native else {}
    return {**nat, "links": n_links, "muscles": n_muscles, "nx": model.nx, "nz": tr.nz,
            "steps": steps, "rhs_instructions": int(S.rhs.n_instructions()),
            "rhs_pinocchio_us": 1e6 * t_pin, "rhs_twin_call_us": 1e6 * t_sym,
            "rhs_twin_vm_us": 1e6 * t_vm, "build_s": t_build, "eval_ms": 1e3 * t_eval,
            "exact_gradient_ms": 1e3 * t_grad, "gradient_per_eval": t_grad / t_eval,
            "J": float(J), "finite": bool(np.isfinite(J) and np.all(np.isfinite(c)))}


def _native(sh, tr, z: np.ndarray, steps: int, repeat: int) -> dict:
    """The same shooting step through musclesim.native.sweeps (C loops, -O1 to bound the
    compile time of the big models): one forward sweep and one forward + reverse (adjoint)
    sweep seeded on the final state — the cost of an exact gradient of a terminal cost, without
    the (cheap, numpy) map from the step controls to z."""
    import casadi as ca

    from musclesim.native.sweeps import StepSweeps

    step = sh._step_function()
    y, tau, h, tf, us = (ca.SX.sym(n, step.size1_in(i)) for i, n in
                         enumerate(("y", "tau", "h", "tf", "us")))
    c = ca.vertcat(tau, h, tf, us)
    fn = ca.Function("chain_step", [y, c], [step(y, tau, h, tf, us), y[0]], {"cse": True})
    t0 = time.perf_counter()
    sw = StepSweeps(fn, nadj=1, flags=("-O1", "-fPIC", "-shared"))
    t_build = time.perf_counter() - t0
    S = len(tr.scheme.stage_fractions)
    m = tr.problem.m
    C = np.zeros((steps, sw.nc))
    C[:, 0] = np.arange(steps) / steps
    C[:, 1] = 1.0 / steps
    C[:, 2] = z[-1]
    C[:, 3:] = np.tile(np.full(m * S, 0.05), (steps, 1))
    p = tr.problem
    y0 = np.concatenate([np.asarray(p.x0, float), np.zeros(tr.n_aug - p.n)])
    seeds = np.zeros((steps, sw.no, 1))
    lam = np.ones((sw.ny, 1))

    def grad():
        Y, _, _ = sw.forward(y0, C)
        sw.reverse(Y, C, seeds, lam=lam)

    t_fwd = _median_time(lambda: sw.forward(y0, C), repeat)
    t_g = _median_time(grad, repeat)
    return {"native_build_s": t_build, "native_eval_ms": 1e3 * t_fwd,
            "native_gradient_ms": 1e3 * t_g}


def slopes(rows: list[dict], key: str) -> dict[int, float]:
    """Exponent p of time ∝ muscles^p at fixed links (least squares in log-log)."""
    out = {}
    for n in sorted({r["links"] for r in rows}):
        sub = [r for r in rows if r["links"] == n]
        if len(sub) > 1:
            x = np.log([r["muscles"] for r in sub])
            y = np.log([r[key] for r in sub])
            out[n] = float(np.polyfit(x, y, 1)[0])
    return out


def affine(rows: list[dict], key: str) -> dict[int, dict[str, float]]:
    """time = a + b · muscles at fixed links (least squares): intercept a, cost b per muscle and
    the largest relative residual (small = linear in the number of muscles)."""
    out = {}
    for n in sorted({r["links"] for r in rows}):
        sub = [r for r in rows if r["links"] == n]
        if len(sub) > 1:
            m = np.array([r["muscles"] for r in sub], float)
            t = np.array([r[key] for r in sub])
            b, a = np.polyfit(m, t, 1)
            out[n] = {"intercept": float(a), "per_muscle": float(b),
                      "max_rel_residual": float(np.max(np.abs(a + b * m - t) / t))}
    return out


def figure(rows: list[dict], path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    panels = [("rhs_twin_vm_us", "twin rhs in casadi (µs)"),
              ("rhs_pinocchio_us", "Pinocchio Model.rhs (µs)"),
              ("exact_gradient_ms", "exact gradient, casadi VM (ms)")]
    if "native_gradient_ms" in rows[0]:
        panels.append(("native_gradient_ms", "adjoint, native C sweeps (ms)"))
    fig, axes = plt.subplots(1, len(panels), figsize=(4.4 * len(panels), 4))
    for ax, (key, label) in zip(axes, panels, strict=True):
        for n in sorted({r["links"] for r in rows}):
            sub = sorted((r for r in rows if r["links"] == n), key=lambda r: r["muscles"])
            ax.loglog([r["muscles"] for r in sub], [r[key] for r in sub], "o-",
                      label=f"{n} links")
        m = np.array(MUSCLES, float)
        ref = min(r[key] for r in rows if r["muscles"] == MUSCLES[0])
        ax.loglog(m, ref * m / m[0], "k:", label="∝ muscles")
        ax.set_xlabel("muscles")
        ax.set_title(label)
        ax.grid(True, which="both", alpha=0.3)
    axes[0].legend()
    fig.suptitle(f"musclesim scaling (generated chains; {rows[0]['steps']} steps, 21 nodes; "
                 f"load {os.getloadavg()[0]:.1f} on {os.cpu_count()} cores)")
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def main(argv: list[str] | None = None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, default=Path("results/scaling"))
    ap.add_argument("--quick", action="store_true", help="2 repeats, 200 steps")
    ap.add_argument("--steps", type=int, default=None)
    ap.add_argument("--native", action="store_true",
                    help="also the C sweeps (musclesim.native): compiles every model, minutes")
    args = ap.parse_args(argv)
    steps = args.steps or (200 if args.quick else 400)
    repeat = 2 if args.quick else 5
    args.out.mkdir(parents=True, exist_ok=True)
    rows = []
    load0 = os.getloadavg()
    with tempfile.TemporaryDirectory() as tmp:
        for n in LINKS:
            for m in MUSCLES:
                rows.append(measure(n, m, steps=steps, repeat=repeat, workdir=Path(tmp),
                                    native=args.native))
                r = rows[-1]
                nat = (f", native gradient {r['native_gradient_ms']:.1f} ms (build "
                       f"{r['native_build_s']:.0f} s)" if args.native else "")
                print(f"  {n:2d} links {m:2d} muscles: rhs {r['rhs_twin_vm_us']:.1f} µs, "
                      f"gradient {r['exact_gradient_ms']:.0f} ms{nat}", flush=True)
    table(f"scaling: {steps} steps, 21 nodes per muscle + t_f; medians of {repeat} "
          f"(load {load0[0]:.2f} -> {os.getloadavg()[0]:.2f}, {os.cpu_count()} cores)",
          ["links", "muscles", "nx", "nz", "SX instr", "Pinocchio µs", "twin call µs",
           "twin VM µs", "1 eval ms", "exact grad ms", "grad/eval", "build s", "finite J"],
          [[r["links"], r["muscles"], r["nx"], r["nz"], r["rhs_instructions"],
            f"{r['rhs_pinocchio_us']:.1f}", f"{r['rhs_twin_call_us']:.1f}",
            f"{r['rhs_twin_vm_us']:.2f}", f"{r['eval_ms']:.1f}", f"{r['exact_gradient_ms']:.0f}",
            f"{r['gradient_per_eval']:.1f}", f"{r['build_s']:.1f}", r["finite"]] for r in rows])
    keys = ["rhs_pinocchio_us", "rhs_twin_vm_us", "exact_gradient_ms"]
    if args.native:
        table("native C sweeps (musclesim.native.sweeps, -O1): forward sweep and forward + "
              "reverse (adjoint) sweep", ["links", "muscles", "build s", "sweep ms",
                                          "adjoint ms", "adjoint / sweep", "VM AD / adjoint"],
              [[r["links"], r["muscles"], f"{r['native_build_s']:.1f}",
                f"{r['native_eval_ms']:.2f}", f"{r['native_gradient_ms']:.2f}",
                f"{r['native_gradient_ms'] / r['native_eval_ms']:.1f}",
                f"{r['exact_gradient_ms'] / r['native_gradient_ms']:.0f}"] for r in rows])
        keys.append("native_gradient_ms")
    exps = {key: slopes(rows, key) for key in keys}
    print("\ngrowth exponent p (time ∝ muscles^p) at fixed links:")
    for key, d in exps.items():
        print(f"  {key:<20} " + ", ".join(f"{n} links: {p:.2f}" for n, p in d.items()))
    fits = {key: affine(rows, key) for key in keys[1:]}
    print("affine fit time = a + b · muscles at fixed links (max relative residual):")
    for key, d in fits.items():
        print(f"  {key:<20} " + "; ".join(
            f"{n} links: a = {f['intercept']:.3g}, b = {f['per_muscle']:.3g}/muscle "
            f"({100 * f['max_rel_residual']:.0f} %)" for n, f in d.items()))
    out = {"rows": rows, "exponents_vs_muscles": exps, "affine_vs_muscles": fits,
           "cpu_count": os.cpu_count(),
           "load": [load0, os.getloadavg()]}
    (args.out / "scaling.json").write_text(json.dumps(out, indent=1))
    figure(rows, args.out / "scaling.png")
    print(f"\nwrote {args.out / 'scaling.json'} and {args.out / 'scaling.png'}")
    return out


if __name__ == "__main__":
    main()
