"""Benchmark of musclesim.multibody (issue 20.1): the general multibody layer against Pinocchio
and against the planar Lagrangian twin (musclesim.model.symbolic).

Prints, as tables:

1. per-call time of Pinocchio's ``pin.rnea`` / ``pin.aba`` / ``pin.crba`` (one Python call,
   preallocated data) and of casadi Functions of :class:`musclesim.multibody.Multibody`'s
   RNEA / ABA / CRBA built on SX and evaluated by casadi's VM: one Python call with numpy
   arrays (casadi's call overhead included), and the VM alone (``f.map(1000)`` on 1000 copies
   of the state, divided by 1000); with the instruction counts ``f.n_instructions()`` (common
   subexpressions merged), for the jumper and Pinocchio's sample humanoid (free-flyer root);
2. for the jumper: instruction counts of this ABA against the twin's
   ``SymbolicModel(model).accelerations`` (which also evaluates the muscle, heel and passive
   torques of the state), against the twin's rigid-body part alone (its Lagrangian formulas
   with τ an input, rebuilt here from the twin's recipe), and of M against the twin's
   ``mass_matrix``;
3. for the jumper, at a few states: this M against the twin's ``mass_matrix``, this
   h = rnea(q, q̇, 0) against the twin's h = τ(x) - M q̈_twin(x) (τ from the numpy model:
   muscle, heel and passive torques), this ABA at τ(x) against the twin's ``accelerations``;
4. agreement with Pinocchio on the test models of tests/test_spatial_dynamics.py (max absolute
   and relative error over three random states; relative to max(1, max |reference|)).

Run: ``python benchmarks/spatial.py`` (about 20 s); ``--repeat N`` calls per timing.
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

import casadi as ca
import numpy as np
import pinocchio as pin

from musclesim.model.model import load_model
from musclesim.model.symbolic import SymbolicModel
from musclesim.multibody import Multibody

LWA = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED
BATCH = 1000  # evaluations per casadi map call: the VM's time without Python's


def per_call(fn, n: int, repeat: int = 5) -> float:
    """Best over ``repeat`` loops of the mean time of ``n`` calls, µs."""
    fn()
    best = np.inf
    for _ in range(repeat):
        t0 = time.perf_counter()
        for _ in range(n):
            fn()
        best = min(best, (time.perf_counter() - t0) / n)
    return best * 1e6


def table(title: str, header: list[str], rows: list[list[object]]) -> None:
    a, b, c = os.getloadavg()
    print(f"\n=== {title}   [load {a:.2f} {b:.2f} {c:.2f}]")
    cells = [header] + [[str(c) for c in r] for r in rows]
    w = [max(len(r[k]) for r in cells) for k in range(len(header))]
    for i, r in enumerate(cells):
        print("  " + "  ".join(s.ljust(w[k]) if k == 0 else s.rjust(w[k])
                               for k, s in enumerate(r)))
        if i == 0:
            print("  " + "  ".join("-" * x for x in w))


def humanoid() -> pin.Model:
    m = pin.buildSampleModelHumanoidRandom()
    lo, up = m.lowerPositionLimit.copy(), m.upperPositionLimit.copy()
    lo[:3], up[:3] = -1.0, 1.0
    m.lowerPositionLimit, m.upperPositionLimit = lo, up
    return m


# ------------------------------------------------------------------ 1. timings
def _timings(name: str, pm: pin.Model, n: int) -> list[list[object]]:
    mb = Multibody(pm)
    data = pm.createData()
    pin.seed(0)
    rng = np.random.default_rng(0)
    q = pin.randomConfiguration(pm)
    v, a = rng.normal(size=pm.nv), rng.normal(size=pm.nv)
    tau = pin.rnea(pm, data, q, v, a)
    rows = []
    for what, pin_fn, args in (("rnea", pin.rnea, (q, v, a)), ("aba", pin.aba, (q, v, tau)),
                               ("crba", pin.crba, (q,))):
        t0 = time.perf_counter()
        f = mb.casadi_function(what)
        build = time.perf_counter() - t0
        batch = f.map(BATCH)
        cols = [np.repeat(np.asarray(x)[:, None], BATCH, axis=1) for x in args]
        rows.append([f"{name} {what}",
                     f"{per_call(lambda: pin_fn(pm, data, *args), n):.2f}",  # noqa: B023
                     f"{per_call(lambda: f(*args), n):.2f}",  # noqa: B023
                     f"{per_call(lambda: batch(*cols), 5) / BATCH:.2f}",  # noqa: B023
                     f.n_instructions(), f"{build * 1e3:.0f}"])
    return rows


def bench_timings(models: dict[str, pin.Model], n: int) -> None:
    rows = [r for name, pm in models.items() for r in _timings(name, pm, n)]
    table("1. per call: Pinocchio (Python call) vs casadi SX Function of musclesim.multibody",
          ["quantity", "pin µs", "casadi call µs", f"casadi VM µs (map {BATCH})",
           "instructions", "build ms"], rows)


# ------------------------------------------------------------------ 2. instruction counts
def twin_rigid_body(pm: pin.Model, g: float) -> ca.Function:
    """The twin's rigid-body part alone, (q, q̇, τ) -> q̈: the Lagrangian of a planar chain of
    revolute-y joints exactly as musclesim.model.symbolic.SymbolicModel writes it (kinematics
    of the pitch φ_j and origins, T and V, M = ∂²T/∂q̇², h = ∂²T/∂q̇∂q q̇ - ∂T/∂q + ∂V/∂q,
    q̈ = solve(M, τ - h)), τ an input instead of the muscle, heel and passive torques."""
    n = pm.nq
    q, qd, tau = ca.SX.sym("q", n), ca.SX.sym("qd", n), ca.SX.sym("tau", n)

    def rot(phi, x, z):
        c, s = ca.cos(phi), ca.sin(phi)
        return c * x + s * z, -s * x + c * z

    phi, px, pz = [], [], []
    ph, ox, oz = 0.0, 0.0, 0.0
    for jid in range(1, pm.njoints):
        t = pm.jointPlacements[jid].translation
        dx, dz = rot(ph, t[0], t[2])
        ox, oz = ox + dx, oz + dz
        ph = ph + q[jid - 1]
        phi.append(ph)
        px.append(ox)
        pz.append(oz)
    T = V = 0
    for jid in range(1, pm.njoints):
        inert = pm.inertias[jid]
        m = float(inert.mass)
        dx, dz = rot(phi[jid - 1], inert.lever[0], inert.lever[2])
        xc, zc = px[jid - 1] + dx, pz[jid - 1] + dz
        vc = ca.jtimes(ca.vertcat(xc, zc), q, qd)
        omega = ca.sum1(qd[:jid])
        T += 0.5 * m * ca.sumsqr(vc) + 0.5 * float(inert.inertia[1, 1]) * omega ** 2
        V += m * g * zc
    dTdqd = ca.gradient(T, qd)
    M = ca.jacobian(dTdqd, qd)
    h = ca.jacobian(dTdqd, q) @ qd - ca.gradient(T, q) + ca.gradient(V, q)
    return ca.Function("twin_qdd", [q, qd, tau], [ca.solve(M, tau - h)], {"cse": True})


def bench_instructions(model, twin: SymbolicModel, mb: Multibody) -> ca.Function:
    x = ca.SX.sym("x", model.nx)
    twin_acc_cse = ca.Function("qdd", [x], twin.accelerations.call([x]), {"cse": True})
    q = ca.SX.sym("q", model.nq)
    twin_M_cse = ca.Function("M", [q], twin.mass_matrix.call([q]), {"cse": True})
    rigid = twin_rigid_body(model.skeleton.model, model.description.gravity)
    aba = mb.casadi_function("aba")
    crba = mb.casadi_function("crba")
    rows = [
        ["musclesim.multibody ABA (q, q̇, τ) -> q̈", aba.n_instructions()],
        ["twin SymbolicModel.accelerations (x) -> q̈, as built (no CSE; includes τ(x))",
         twin.accelerations.n_instructions()],
        ["  the same with CSE", twin_acc_cse.n_instructions()],
        ["twin's rigid-body Lagrangian alone (q, q̇, τ) -> q̈, CSE", rigid.n_instructions()],
        ["musclesim.multibody CRBA (q) -> M", crba.n_instructions()],
        ["twin SymbolicModel.mass_matrix (q) -> M, as built", twin.mass_matrix.n_instructions()],
        ["  the same with CSE", twin_M_cse.n_instructions()],
    ]
    table("2. jumper: casadi instruction counts", ["function", "instructions"], rows)
    smaller = "musclesim.multibody's ABA" if aba.n_instructions() < min(
        rigid.n_instructions(), twin_acc_cse.n_instructions()) else "the twin"
    print(f"  smaller: {smaller} ({aba.n_instructions()} against {rigid.n_instructions()} for "
          f"the twin's rigid-body part, {twin.accelerations.n_instructions()} for its "
          "accelerations with τ(x))")
    return rigid


# ------------------------------------------------------------------ 3. twin agreement
def bench_twin(model, twin: SymbolicModel, mb: Multibody, rigid: ca.Function) -> None:
    rng = np.random.default_rng(1)
    sl = model.slices
    worst = {k: [0.0, 0.0] for k in ("M", "h", "aba", "g", "rigid")}

    def upd(key, x, ref):
        err = float(np.max(np.abs(x - ref)))
        worst[key][0] = max(worst[key][0], err)
        worst[key][1] = max(worst[key][1], err / max(1.0, float(np.max(np.abs(ref)))))

    x0 = model.standing_state()
    for k in range(5):
        x = x0.copy()
        if k:
            x[sl["q"]] += rng.uniform(-0.4, 0.4, model.nq)
            x[sl["qdot"]] = rng.uniform(-4, 4, model.nq)
            x[sl["activation"]] = rng.uniform(0.05, 1.0, model.n_muscles)
            x[sl["tendon_force"]] = rng.uniform(0.0, 0.5, model.n_muscles) * model.muscles.F0
        q, qd, F = x[sl["q"]], x[sl["qdot"]], x[sl["tendon_force"]]
        tau = model.muscle_torques(q, F) + model.heel_torque(q, qd) + model.passive_torque(q)
        if model.seat is not None:
            tau = tau + model.seat_forces(q, qd)[1]
        M_twin = np.array(twin.mass_matrix(q))
        qdd_twin = np.array(twin.accelerations(x)).ravel()
        h_twin = tau - M_twin @ qdd_twin
        upd("M", mb.crba(q), M_twin)
        upd("h", mb.rnea(q, qd, np.zeros(model.nq)), h_twin)
        upd("g", mb.gravity(q), np.array(twin.gravity(q)).ravel())
        upd("aba", mb.aba(q, qd, tau), qdd_twin)
        upd("rigid", mb.aba(q, qd, tau), np.array(rigid(q, qd, tau)).ravel())
    names = {"M": "M: crba vs twin mass_matrix",
             "h": "h: rnea(q, q̇, 0) vs twin τ(x) - M q̈_twin(x)",
             "g": "g: gravity vs twin gravity",
             "aba": "q̈: aba(q, q̇, τ(x)) vs twin accelerations(x)",
             "rigid": "q̈: aba vs the rigid-body Lagrangian of §2"}
    table("3. jumper: musclesim.multibody vs the twin (standing + 4 random states)",
          ["quantity", "max abs", "max rel"],
          [[names[k], f"{a:.1e}", f"{r:.1e}"] for k, (a, r) in worst.items()])


# ------------------------------------------------------------------ 4. Pinocchio agreement
def bench_agreement() -> None:
    sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))
    from test_spatial_dynamics import MODELS  # the test models (this is a development run)

    rows = []
    for name, make in MODELS.items():
        pm = make()
        mb = Multibody(pm)
        data = pm.createData()
        pin.seed(7)
        rng = np.random.default_rng(7)
        worst: dict[str, list[float]] = {}

        def upd(key, x, ref, worst=worst):
            x, ref = np.asarray(x, float), np.asarray(ref, float)
            err = float(np.max(np.abs(x - ref), initial=0.0))
            w = worst.setdefault(key, [0.0, 0.0])
            w[0] = max(w[0], err)
            w[1] = max(w[1], err / max(1.0, float(np.max(np.abs(ref), initial=0.0))))

        for _ in range(3):
            q = pin.randomConfiguration(pm)
            v, a = rng.normal(size=pm.nv), rng.normal(size=pm.nv)
            tau = mb.rnea(q, v, a)
            upd("rnea", tau, pin.rnea(pm, data, q, v, a))
            Mp = pin.crba(pm, data, q)
            upd("crba", mb.crba(q), np.triu(Mp) + np.triu(Mp, 1).T)
            upd("aba", mb.aba(q, v, tau), pin.aba(pm, data, q, v, tau))
            upd("aba(rnea(a))", mb.aba(q, v, tau), a)
            upd("gravity", mb.gravity(q), pin.computeGeneralizedGravity(pm, data, q))
            upd("com", mb.com(q), pin.centerOfMass(pm, data, q))
            pin.forwardKinematics(pm, data, q)
            pin.updateFramePlacements(pm, data)
            pin.computeJointJacobians(pm, data, q)
            for f, (R, p) in enumerate(mb.frame_placements(q)):
                upd("frames", np.column_stack([R, p]),
                    np.column_stack([data.oMf[f].rotation, data.oMf[f].translation]))
                upd("J point", mb.point_jacobian(q, f), pin.getFrameJacobian(pm, data, f, LWA)[:3])
            upd("J com", mb.com_jacobian(q), pin.jacobianCenterOfMass(pm, data, q))
        keys = list(worst)
        rows.append([name, f"{pm.nv}"] + [f"{worst[k][0]:.0e}/{worst[k][1]:.0e}" for k in keys])
    table("4. agreement with Pinocchio, max abs / max rel over 3 random states",
          ["model", "nv"] + keys, rows)


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=2000, help="calls per timing loop")
    args = ap.parse_args(argv)
    t0 = time.perf_counter()
    model = load_model()
    pm = model.skeleton.model
    bench_timings({"jumper": pm, "humanoid": humanoid()}, args.repeat)
    twin = SymbolicModel(model)
    mb = Multibody(pm)
    rigid = bench_instructions(model, twin, mb)
    bench_twin(model, twin, mb, rigid)
    bench_agreement()
    print(f"\n({time.perf_counter() - t0:.1f} s)")


if __name__ == "__main__":
    main()
