"""Stick figures of the body (the filmstrip movement papers draw): the foot triangle, shank,
thigh, trunk and head at evenly spaced instants, side by side on a ground line, with the COM
and, for a model with a seat, the seat. Drawn on matplotlib's Agg canvas (no pyplot)."""

from __future__ import annotations

import logging
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from matplotlib.patches import Circle

from ..trajectory import Trajectory
from .analysis import contact_phase, role_links

log = logging.getLogger("musclesim.results.stick")

STICK_POINTS = ("toe", "heel", "ankle", "knee", "hip", "head")
HEAD_DEFAULT = (0.64, 0.10)  # head centre up the HAT z axis and its radius (m): the URDF's visual


def head_geometry(model) -> tuple[float, float]:
    """(height of the head centre up the HAT frame's z axis, head radius), m.

    Read from the first sphere visual of the HAT link in the URDF (only its origin's z is used);
    the shipped jumper's (0.64, 0.10) when the URDF has no such visual.
    """
    hat = role_links(model)["hip"]
    try:
        root = ET.parse(model.description.urdf).getroot()
    except (OSError, ET.ParseError):
        return HEAD_DEFAULT
    for link in root.iter("link"):
        if link.get("name") != hat:
            continue
        for vis in link.iter("visual"):
            sphere = vis.find("geometry/sphere")
            origin = vis.find("origin")
            if sphere is None or origin is None:
                continue
            xyz = [float(v) for v in origin.get("xyz", "0 0 0").split()]
            return float(xyz[2]), float(sphere.get("radius", HEAD_DEFAULT[1]))
    return HEAD_DEFAULT


def stick_points(model, q: np.ndarray) -> dict[str, np.ndarray]:
    """World (x, z) points, m, of the stick figure at joint angles ``q`` (nq,).

    ``toe`` (the contact hinge, the foot frame's origin), ``heel`` (the heel-spring point),
    ``ankle``, ``knee``, ``hip`` (the origins of the shank, thigh and HAT frames) and ``head``
    (the head centre, :func:`head_geometry` up the HAT frame's z axis).
    """
    q = np.asarray(q, float)
    if q.shape != (model.nq,):
        raise ValueError(f"q must have shape ({model.nq},) (one angle per joint "
                         f"{', '.join(model.joint_names)}), not {q.shape}")
    pl = model.skeleton.placements(q)
    links = role_links(model)
    heel = model.description.heel
    head_z, _ = head_geometry(model)

    def world(link: str, xyz) -> np.ndarray:
        return (pl[link] @ np.append(np.asarray(xyz, float), 1.0))[[0, 2]]

    return {"toe": pl[links["contact"]][[0, 2], 3].copy(),
            "heel": world(heel.link, heel.point),
            "ankle": pl[links["ankle"]][[0, 2], 3].copy(),
            "knee": pl[links["knee"]][[0, 2], 3].copy(),
            "hip": pl[links["hip"]][[0, 2], 3].copy(),
            "head": world(links["hip"], (0.0, 0.0, head_z))}


def stick_instants(traj: Trajectory, n: int) -> np.ndarray:
    """``n`` evenly spaced times from the first sample to the last, s."""
    t = np.asarray(traj.t, float)
    return np.linspace(t[0], t[-1], n) if t[-1] > t[0] else t[:1].copy()


def _check_stick_input(traj: Trajectory, n) -> None:
    if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or n < 2:
        raise ValueError(f"n must be an integer >= 2 (the number of instants drawn, the first "
                         f"and last included), not {n!r}")
    if len(np.asarray(traj.t)) == 0 or np.asarray(traj.x).size == 0:
        raise ValueError("traj must hold at least one sample (t and x are empty); "
                         "give the motion to draw, first sample to last")


def fig_stick_figures(model, traj: Trajectory, path: str | Path, *, n: int = 10,
                      label: str | None = None, title: str | None = None,
                      phase: str | None = None) -> Path:
    """Stick figures of the body at ``n`` evenly spaced instants of a motion.

    The trajectory is cut at its ``liftoff`` event if it has one (:func:`contact_phase`; the
    title then defaults to "standing to lift-off" and times are labelled in percent of contact),
    so the instants run from its first sample to lift-off or to its last sample (percent of
    movement time; ``phase`` names the span in the labels, "contact" or "movement", instead);
    a model with a seat has its seat drawn behind each figure; joint
    angles between samples are interpolated linearly. Each instant is drawn side by side,
    shifted forward so none overlap: the foot triangle toe–heel–ankle, shank, thigh, HAT (hip to
    the base of the head) with the head as a circle (:func:`head_geometry`), and the
    whole-body COM as a red dot, on a ground line, labelled with its time (s) and percent of
    contact (or movement) time. Returns ``path``.

    Raises ValueError for ``n`` < 2 or an empty trajectory.
    """
    _check_stick_input(traj, n)
    ct = contact_phase(traj)
    if phase is None:
        phase = "contact" if "liftoff" in traj.events else "movement"
    if title is None:
        title = "standing to lift-off" if phase == "contact" else "first to last sample"
    t = np.asarray(ct.t, float)
    Q = np.column_stack([np.asarray(ct[f"q/{j}"], float) for j in model.joint_names])
    times = stick_instants(ct, n)
    qs = [np.array([np.interp(ti, t, Q[:, j]) for j in range(model.nq)]) for ti in times]
    figs = [stick_points(model, q) for q in qs]
    coms = [model.skeleton.center_of_mass(q)[[0, 2]] for q in qs]
    _, head_r = head_geometry(model)

    # one spacing for all: the widest spread of any point about its own toe, plus a gap
    rel = np.array([[p[k] - p["toe"] for k in STICK_POINTS] for p in figs])  # (m, 6, 2)
    lo = min(rel[..., 0].min(), (rel[:, -1, 0] - head_r).min())
    hi = max(rel[..., 0].max(), (rel[:, -1, 0] + head_r).max())
    step = max(0.55, hi - lo + 0.12)
    top = max(rel[..., 1].max(), (rel[:, -1, 1] + head_r).max())

    m = len(times)
    width_m = (m - 1) * step + (hi - lo) + 0.2
    height_m = top + 0.45
    fig_w = float(np.clip(1.15 * m + 1.0, 6.0, 24.0))
    fig = Figure(figsize=(fig_w, max(3.2, fig_w * height_m / width_m + 0.8)),
                 layout="constrained")
    FigureCanvasAgg(fig)
    ax = fig.subplots()
    span = t[-1] - t[0]
    ax.axhline(0.0, color="0.45", lw=1.2, zorder=0)
    ax.axhspan(-0.06, 0.0, color="0.88", lw=0, zorder=0)
    seg = {"color": "black", "lw": 2.0, "solid_capstyle": "round", "solid_joinstyle": "round"}
    for k, (p, com, ti) in enumerate(zip(figs, coms, times, strict=True)):
        dx = k * step - p["toe"][0]
        P = {name: v + np.array([dx, 0.0]) for name, v in p.items()}
        foot = np.array([P["toe"], P["heel"], P["ankle"], P["toe"]])
        ax.plot(foot[:, 0], foot[:, 1], **seg)
        leg = np.array([P["ankle"], P["knee"], P["hip"]])
        ax.plot(leg[:, 0], leg[:, 1], **seg)
        up = P["head"] - P["hip"]
        neck = P["hip"] + up * (1.0 - head_r / np.linalg.norm(up))
        ax.plot([P["hip"][0], neck[0]], [P["hip"][1], neck[1]], **seg)
        ax.add_patch(Circle(tuple(P["head"]), head_r, fill=False, ec="black", lw=2.0))
        joints = np.array([P["ankle"], P["knee"], P["hip"]])
        ax.plot(joints[:, 0], joints[:, 1], "o", ms=3.5, mfc="white", mec="black", mew=1.0)
        ax.plot(com[0] + dx, com[1], "o", ms=6, color="tab:red", mec="white", mew=0.8,
                zorder=5)
        if model.seat is not None:  # the chair seat, behind its front edge
            edge = model.seat.front_edge - p["toe"][0] + k * step
            ax.plot([edge - 0.3, edge], [model.seat.height] * 2, color="tab:brown", lw=3,
                    solid_capstyle="butt", zorder=0)
        pct = 100.0 * (ti - t[0]) / span if span > 0 else 0.0
        ax.text(k * step - 0.09, -0.09, f"{ti - t[0]:.3f} s\n{pct:.0f} %", ha="center",
                va="top", fontsize=8)
    ax.text(lo - 0.05, -0.09, f"time\n% of {phase}", ha="right", va="top", fontsize=7,
            color="0.35")
    ax.set_aspect("equal")
    ax.set_xlim(lo - 0.25, (m - 1) * step + hi + 0.05)
    ax.set_ylim(-0.3, top + 0.1)
    ax.set_yticks(np.arange(0.0, top + 0.1, 0.5))
    ax.set_ylabel("height (m)", fontsize=8)
    ax.set_xticks([])
    for side in ("top", "right", "bottom"):
        ax.spines[side].set_visible(False)
    ax.spines["left"].set_bounds(0.0, float(np.arange(0.0, top + 0.1, 0.5)[-1]))
    ax.tick_params(labelsize=7)
    sub = f"\n{label}" if label else ""
    fig.suptitle(f"Stick figures, {title}{sub}\n"
                 f"{m} instants evenly spaced in time over {span:.3f} s of {phase}, drawn "
                 f"{step:.2f} m apart (the offset is for display only); red dot: whole-body COM",
                 fontsize=9)
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    log.info("wrote %s", path)
    return path
