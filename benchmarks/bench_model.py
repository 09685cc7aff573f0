"""Benchmark of the musculoskeletal model (issue 2): rhs cost, simulation cost, RK4 step limit.

Prints, as tables:

1. time per evaluation of ẋ = f(x, u) (Eqs. 29–32): the Pinocchio/numpy ``Model.rhs`` and the
   casadi twin's ``rhs_numpy``;
2. wall time of a 1.2 s forward simulation from the standing state at the excitation that holds
   a = 0.05 (Eq. 32 steady state), fixed-step RK4 at dt = 0.2 ms, both rhs variants;
3. the linearisation at the standing state: eigenvalues of ∂f/∂x of the symbolic rhs, the most
   negative one and the explicit RK4 limit 2.785/|λ| (2.785 = extent of RK4's stability region on
   the negative real axis), compared with assets/README.md §6 (−5767 s⁻¹; heel mode
   −151.1 ± 20.2j s⁻¹ standing and 1793 s⁻¹ → 1.55 ms over the CMJ range);
4. the largest stable RK4 step found empirically: bisection on the number of steps of a 0.3 s
   simulation from standing, "stable" meaning finite and within tolerance of a fine
   (dt = 25 µs) reference at t = 0.3 s;
5. the stiffest tendon state met along the 1.2 s simulation (∂(dF_T/dt)/∂F_T, Eq. 30).

Run: ``python benchmarks/bench_model.py`` (about a minute).
"""

from __future__ import annotations

import argparse
import statistics
import time
from collections.abc import Callable

import casadi as ca
import numpy as np
from scipy.optimize import brentq

import musclesim as ms
from musclesim.model.musculotendon import tendon_force_rate_dF

RK4_REAL_AXIS = 2.785293563405282  # RK4 stability interval on the negative real axis: h|λ| < this
REF_TENDON_EIG = -5767.0  # assets/README.md §6: GMAX at the standing state, 1/s
REF_HEEL_EIG_STANDING = complex(-151.1, 20.2)  # §6
REF_HEEL_EIG_MAX = 1793.0  # §6: largest |λ| of the heel mode over the CMJ range, 1/s
REF_HEEL_RK4_LIMIT = 1.55e-3  # §6, s
WORST_HEEL_POSTURE_DEG = (-30.0, 110.0, 0.0)  # §6: ankle dorsiflexion, knee flexion, hip flexion


def holding_excitation(model, a: float = 0.05) -> float:
    """Excitation u with da/dt = 0 at activation a (Eq. 32: 0.0347665 for a = 0.05, §7)."""
    return brentq(lambda u: float(model.activation.rate(np.array([a]), np.array([u]))[0]),
                  0.0, 1.0, xtol=1e-14)


def time_per_call(f: Callable[[], object], repeat: int = 7, number: int = 500) -> float:
    """Median over ``repeat`` runs of the mean time of ``number`` calls, s."""
    f()
    runs = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        for _ in range(number):
            f()
        runs.append((time.perf_counter() - t0) / number)
    return statistics.median(runs)


def state_error(model, x: np.ndarray, x_ref: np.ndarray) -> float:
    """Normalised error: q in 1e-4 rad, q̇ in 1e-3 rad/s, a in 1e-5, F_T in 1e-4 F0 (≤ 1 ⇒ ok)."""
    s = model.slices
    e = [np.abs(x[s["q"]] - x_ref[s["q"]]) / 1e-4,
         np.abs(x[s["qdot"]] - x_ref[s["qdot"]]) / 1e-3,
         np.abs(x[s["activation"]] - x_ref[s["activation"]]) / 1e-5,
         np.abs(x[s["tendon_force"]] - x_ref[s["tendon_force"]]) / (1e-4 * model.muscles.F0)]
    return float(max(np.max(v) for v in e))


def table(title: str, header: list[str], rows: list[list[object]]) -> None:
    cells = [[str(c) for c in r] for r in rows]
    w = [max(len(h), *(len(r[i]) for r in cells)) for i, h in enumerate(header)]
    print(f"\n{title}")
    print("  ".join(h.ljust(w[i]) for i, h in enumerate(header)))
    print("  ".join("-" * n for n in w))
    for r in cells:
        print("  ".join(c.ljust(w[i]) for i, c in enumerate(r)))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--quick", action="store_true", help="fewer repetitions")
    args = ap.parse_args()
    number = 100 if args.quick else 500

    model = ms.load_model()
    sym = model.symbolic
    x0 = model.standing_state()
    u_hold = holding_excitation(model)
    u = np.full(model.nu, u_hold)

    # --- 1. rhs cost -----------------------------------------------------------------------
    t_np = time_per_call(lambda: model.rhs(0.0, x0, u), number=number)
    t_sym = time_per_call(lambda: sym.rhs_numpy(0.0, x0, u), number=number)
    t_grf = time_per_call(lambda: model.ground_reaction(x0), number=number)
    table("1. time per rhs evaluation (standing state, u holding a = 0.05)",
          ["rhs", "µs/call", "ratio to numpy"],
          [["Model.rhs (Pinocchio ABA + numpy muscles)", f"{t_np * 1e6:.1f}", "1.00"],
           ["SymbolicModel.rhs_numpy (casadi SX Function)", f"{t_sym * 1e6:.1f}",
            f"{t_sym / t_np:.2f}"],
           ["Model.ground_reaction (lift-off check, once per step)", f"{t_grf * 1e6:.1f}",
            f"{t_grf / t_np:.2f}"]])

    # --- 2. 1.2 s simulations --------------------------------------------------------------
    dt = 2e-4
    rows = []
    trajs = {}
    for name, rhs in (("Model.rhs", None), ("symbolic rhs_numpy", sym.rhs_numpy)):
        t0 = time.perf_counter()
        tr = ms.simulate(model, x0, u_hold, 1.2, dt=dt, rhs=rhs, stop_at_liftoff=False)
        wall = time.perf_counter() - t0
        trajs[name] = tr
        n_steps = len(tr.t) - 1
        rows.append([name, f"{dt * 1e3:.2f}", n_steps, f"{wall:.2f}",
                     f"{wall / n_steps * 1e6:.0f}", f"{wall / 1.2:.2f}"])
    liftoff = ms.simulate(model, x0, u_hold, 1.2, dt=dt, rhs=sym.rhs_numpy).events.get("liftoff")
    table(f"2. 1.2 s forward simulation from standing, u = {u_hold:.7f}, RK4 "
          "(ms.simulate, stop_at_liftoff=False)",
          ["rhs", "dt (ms)", "steps", "wall (s)", "µs/step", "wall / simulated time"], rows)
    print(f"   (with stop_at_liftoff=True it stops at t = {liftoff:.4f} s: the body has slowly "
          "collapsed forward over the toes and F_v reaches 0)" if liftoff else "")

    # --- 3. linearisation at the standing state --------------------------------------------
    jac = ca.Function("J", [sym._x, sym._u], [ca.jacobian(sym.rhs(sym._x, sym._u), sym._x)])
    J = np.asarray(jac(x0, u))
    eig = np.linalg.eigvals(J)
    lam_min = eig[np.argmin(eig.real)]
    s = model.slices
    sf = s["tendon_force"]
    p = model.unpack(x0)
    dFdF = tendon_force_rate_dF(p.F, model.musculotendon_lengths(p.q), np.zeros(model.n_muscles),
                                p.a, model.muscles)
    k_stiff = int(np.argmin(dFdF))
    heel = model.heel
    c = model.contact_index
    I_eff = 1.0 / np.linalg.inv(model.mass_matrix(p.q))[c, c]
    heel_st = heel.eigenvalues(I_eff)
    ank, kne, hip = WORST_HEEL_POSTURE_DEG
    q_w = np.zeros(model.nq)
    q_w[model.joint_index["ankle"]] = np.deg2rad(ank)
    q_w[model.joint_index["knee"]] = -np.deg2rad(kne)
    q_w[model.joint_index["hip"]] = np.deg2rad(hip)
    I_w = 1.0 / np.linalg.inv(model.mass_matrix(q_w))[c, c]
    heel_w = heel.eigenvalues(I_w)
    heel_w_max = float(np.max(np.abs(heel_w)))
    # the heel mode in the mechanical block of ∂f/∂x (q, q̇ with a and F_T frozen): the complex
    # pair (the other roots are the slow, partly unstable, postural modes)
    kin = np.r_[s["q"].start:s["q"].stop, s["qdot"].start:s["qdot"].stop]
    mech = np.linalg.eigvals(J[np.ix_(kin, kin)])
    heel_mech = mech[np.argmin(np.abs(mech - heel_st[0]))]
    rows = [
        ["most negative eigenvalue of ∂f/∂x (1/s)", f"{lam_min.real:.1f}",
         f"{REF_TENDON_EIG:.0f}", f"{lam_min.real / REF_TENDON_EIG:.4f}"],
        [f"∂(dF_T/dt)/∂F_T, stiffest muscle ({model.muscle_names[k_stiff]}) (1/s)",
         f"{dFdF[k_stiff]:.1f}", f"{REF_TENDON_EIG:.0f}", f"{dFdF[k_stiff] / REF_TENDON_EIG:.4f}"],
        ["RK4 limit 2.785/|λ_min| (ms)", f"{RK4_REAL_AXIS / abs(lam_min.real) * 1e3:.4f}",
         f"{RK4_REAL_AXIS / abs(REF_TENDON_EIG) * 1e3:.4f}",
         f"{abs(REF_TENDON_EIG) / abs(lam_min.real):.4f}"],
        ["heel mode standing, I_eff s² + c s + k = 0 (1/s)",
         f"{heel_st[0].real:.1f}{heel_st[0].imag:+.1f}j",
         f"{REF_HEEL_EIG_STANDING.real:.1f}{REF_HEEL_EIG_STANDING.imag:+.1f}j",
         f"{abs(heel_st[0]) / abs(REF_HEEL_EIG_STANDING):.4f}"],
        ["heel mode, (q, q̇) block of ∂f/∂x, a and F_T frozen (1/s)",
         f"{heel_mech.real:.1f}{abs(heel_mech.imag):+.1f}j",
         f"{REF_HEEL_EIG_STANDING.real:.1f}{REF_HEEL_EIG_STANDING.imag:+.1f}j",
         f"{abs(heel_mech) / abs(REF_HEEL_EIG_STANDING):.4f}"],
        [f"heel mode max |λ| at {WORST_HEEL_POSTURE_DEG} (1/s)", f"{heel_w_max:.1f}",
         f"{REF_HEEL_EIG_MAX:.0f}", f"{heel_w_max / REF_HEEL_EIG_MAX:.4f}"],
        ["heel-mode RK4 limit 2.785/|λ| (ms)", f"{RK4_REAL_AXIS / heel_w_max * 1e3:.3f}",
         f"{REF_HEEL_RK4_LIMIT * 1e3:.2f}",
         f"{RK4_REAL_AXIS / heel_w_max / REF_HEEL_RK4_LIMIT:.4f}"],
    ]
    table("3. linearisation at the standing state (symbolic twin, exact Jacobian)",
          ["quantity", "ours", "assets/README.md §6", "ours / ref"], rows)
    srt = np.sort_complex(eig)
    print("   10 most negative eigenvalues (1/s): "
          + ", ".join(f"{e.real:.1f}" + (f"{e.imag:+.1f}j" if abs(e.imag) > 1e-6 else "")
                      for e in srt[:10]))
    tendon_eigs = {n: float(v) for n, v in zip(model.muscle_names, dFdF, strict=True)}
    print("   ∂(dF_T/dt)/∂F_T per muscle (1/s): "
          + ", ".join(f"{n} {v:.1f}" for n, v in tendon_eigs.items()))

    # --- 4. empirical largest stable RK4 step -----------------------------------------------
    T = 0.3
    n_ref = 12000
    t0 = time.perf_counter()
    x_ref = ms.simulate(model, x0, u_hold, T, dt=T / n_ref, rhs=sym.rhs_numpy,
                        stop_at_liftoff=False).x[-1]
    t_ref = time.perf_counter() - t0

    def ok(n: int) -> tuple[bool, float]:
        try:
            tr = ms.simulate(model, x0, u_hold, T, dt=T / n, rhs=sym.rhs_numpy,
                             stop_at_liftoff=False, record_every=10 ** 9)
        except ms.IntegrationError:
            return False, float("inf")
        err = state_error(model, tr.x[-1], x_ref)
        return bool(np.isfinite(err) and err <= 1.0), err

    lo, hi = 150, 1500  # n = 150 (2 ms) fails, n = 1500 (0.2 ms) passes: checked below
    ok_hi, err_hi = ok(hi)
    ok_lo, err_lo = ok(lo)
    assert ok_hi and not ok_lo, (err_hi, err_lo)
    while hi - lo > 1:
        mid = (lo + hi) // 2
        if ok(mid)[0]:
            hi = mid
        else:
            lo = mid
    h_stable, h_unstable = T / hi, T / lo
    scan = [(n, *ok(n)) for n in (hi - 6, hi - 3, hi - 1, hi, hi + 1, hi + 3, hi + 6)]
    monotone = all(flag == (n >= hi) for n, flag, _ in scan)
    predicted = RK4_REAL_AXIS / abs(lam_min.real)
    rows = [
        ["largest stable step (0.3 s from standing)", f"{h_stable * 1e3:.4f}",
         f"{predicted * 1e3:.4f}", f"{h_stable / predicted:.4f}",
         f"{RK4_REAL_AXIS / abs(REF_TENDON_EIG) * 1e3:.4f}"],
        ["smallest unstable step found", f"{h_unstable * 1e3:.4f}", "", "", ""],
        ["recommended fixed step (§6, used by the tests)", "0.2000", "", "", "0.2"],
    ]
    table(f"4. empirical RK4 limit (bisection on n steps over {T} s; reference dt = "
          f"{T / n_ref * 1e6:.0f} µs, {t_ref:.1f} s)",
          ["quantity", "h (ms)", "2.785/|λ_min| (ms)", "h / prediction",
           "from §6's −5767 (ms)"], rows)
    print("   around the limit (n steps, h ms, ok, normalised error): "
          + "; ".join(f"{n}, {T / n * 1e3:.4f}, {'ok' if f else 'FAIL'}, {e:.2g}"
                      for n, f, e in scan)
          + ("" if monotone else "   [not monotone near the limit]"))

    # --- 5. stiffness met along the 1.2 s simulation ----------------------------------------
    tr = trajs["symbolic rhs_numpy"]
    t_end = liftoff if liftoff else tr.t[-1]
    worst = (0.0, 0.0, "")
    first_over = None  # first time the stiffest tendon state leaves the dt = 0.2 ms RK4 region
    for k in range(0, int(np.searchsorted(tr.t, t_end)), 10):
        xs = model.unpack(tr.x[k])
        lam = tendon_force_rate_dF(xs.F, model.musculotendon_lengths(xs.q),
                                   -model.moment_arms(xs.q) @ xs.qd, xs.a, model.muscles)
        i = int(np.argmin(lam))
        if lam[i] < worst[0]:
            worst = (float(lam[i]), float(tr.t[k]), model.muscle_names[i])
        if first_over is None and lam[i] * dt < -RK4_REAL_AXIS:
            first_over = (float(tr.t[k]), model.muscle_names[i], float(lam[i]))
    table(f"5. stiffest tendon state along the 1.2 s simulation up to lift-off (t ≤ {t_end:.3f}"
          " s; every 10th step, dt = 0.2 ms)",
          ["min ∂(dF_T/dt)/∂F_T (1/s)", "at t (s)", "muscle", "RK4 limit (ms)",
           "vs standing limit"],
          [[f"{worst[0]:.0f}", f"{worst[1]:.3f}", worst[2],
            f"{RK4_REAL_AXIS / abs(worst[0]) * 1e3:.4f}",
            f"{abs(lam_min.real) / abs(worst[0]):.3f}"]])
    if first_over:
        print(f"   the 0.2 ms step leaves RK4's stability interval first at t = {first_over[0]:.3f}"
              f" s ({first_over[1]} nearing slack, {first_over[2]:.0f} 1/s); from then on the"
              " slack hold of ms.simulate (F_T ≥ 0) catches its overshoots")
    F_min = tr.x[: int(np.searchsorted(tr.t, t_end)), sf].min(axis=0)
    print("   min F_T up to then (N): " + ", ".join(
        f"{n} {v:.1f}" for n, v in zip(model.muscle_names, F_min, strict=True)))


if __name__ == "__main__":
    main()
