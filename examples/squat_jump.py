"""The maximum-height squat jump: the countermovement jump's problem from a static squat.

    python examples/squat_jump.py [--model M.toml] [--out results/squat_jump] [--quick]

A squat jump starts from rest in a squat and may not sink first. Posed through the front door:
the jump problem of ``tasks.cmj`` (lift-off EventTime, Eq. 33, joint ranges and friction) with
(1) x0 a static squat held by the least squared activations
(:func:`musclesim.model.equilibrium.static_state`) and (2) one more path row, the COM's vertical
velocity ≥ 0 (no countermovement). Outputs and audit are the CMJ's (tasks.cmj.report).

Squat posture: the lowest posture of our countermovement-jump optimum (`make demo` on the
shipped model, 2026-12-16: ankle 33.0°, knee −83.3°, hip 83.6° at the COM's lowest point),
rounded, so that the SJ starts where the CMJ turns, as in the comparisons of Bobbert et
al. (1996, Med. Sci. Sports Exerc. 28:1402) and Bobbert & Casius (2005, Med. Sci. Sports
Exerc. 37:440). Held statically with every activation >= 0.05.
"""

from __future__ import annotations

import argparse
import sys
from dataclasses import replace
from pathlib import Path

import numpy as np

import musclesim as ms
from musclesim.model.equilibrium import static_state
from musclesim.tasks import cmj as C

SQUAT_DEG = {"ankle": 33.0, "knee": -83.0, "hip": 84.0}  # model q convention (degrees)


def build(model: ms.Model, horizon: float = 0.6) -> C.CMJ:
    """The squat-jump problem on ``model``."""
    import casadi as ca

    q = np.zeros(model.nq)
    for name, deg in SQUAT_DEG.items():
        q[model.joint_index[name]] = np.radians(deg)
    jump = C.build_problem(model, horizon=horizon, x0=static_state(model, q).x)
    validity, S = jump.problem.path_control_inequality, model.symbolic

    def no_sinking(t, x, u):  # the jump's rows and -v_COM <= 0 (m/s, scaled like them)
        return ca.vertcat(validity(t, x, u), -C.PATH_SCALE * S.com(x)[1][1])

    return replace(jump, problem=replace(jump.problem, path_control_inequality=no_sinking,
                                         name="squat jump"))


def guess(model: ms.Model, nodes: int, horizon: float) -> np.ndarray:
    """Extensors on from t = 0 (the countermovement profile's levels, no delay), TA off."""
    prof = C.countermovement_profile(model, onset={n: 0.0 for n in model.muscle_names
                                                   if n != "TA"}, ramp=0.02)
    return C.countermovement_guess(model, nodes, horizon, profile=prof)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--model", help="model file (TOML); default: the shipped jumper")
    ap.add_argument("--out", default="results/squat_jump", type=Path)
    ap.add_argument("--quick", action="store_true", help="one stage, 11 nodes, 2100 steps")
    args = ap.parse_args(argv)
    model = ms.load_model(args.model) if args.model else ms.load_model()
    sj = build(model)
    nodes = 11 if args.quick else 21
    sol, stages = C.solve_staged(sj, guess(model, nodes, 0.6), quick=args.quick)
    result = C.checked(C.CMJResult(model=model, cmj=sj, solution=sol,
                                   trajectory=sol.trajectory, stages=stages, starts=[]))
    paths = C.report.write_cmj_outputs(args.out, result)
    h = -sol.J - sj.standing_com_height
    status = "PASSED" if result.audit.passed else "FAILED"
    print(f"squat jump: {100 * h:.1f} cm above standing, lift-off {sol.tf:.3f} s; audit "
          f"{status}; outputs in {paths['summary_json'].parent}")
    print(result.audit.table())
    return 0 if result.audit.passed else 3


if __name__ == "__main__":
    sys.exit(main())
