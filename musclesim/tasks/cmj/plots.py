"""PNG figures of a countermovement jump like the paper's Figs. 5–8, against percent of contact.

* ``fig5_joint_angles.png``  ankle, knee and hip anatomical angles (deg, 180° = full extension);
* ``fig6_ground_forces.png`` vertical and fore-aft ground reaction force (body weights), the
  subjects' peak vertical range 1.8–3.2 BW and their |F_h| < 0.5 BW band shaded;
* ``fig7_excitations.png``   excitation u (solid) and activation a (dashed) of each muscle;
* ``fig8_com.png``           COM vertical acceleration (the subjects' mean peak, 14 m/s², marked),
  velocity and displacement from standing;
* ``fig_stick_figures.png``  stick figures of the body at evenly spaced instants from standing
  (t = 0) to lift-off, side by side (the filmstrip biomechanics papers draw a jump with).

Time axis: percent of ground contact time, 0 % = the first sample (standing in static
equilibrium, t = 0, which is the paper's 0 % for its *model*) and 100 % = lift-off. The paper's
0 % for its *subjects* is where F_v has fallen to 95 % of body weight; that instant of the
first trajectory is marked by a thin vertical line in every figure.

An optional second trajectory (e.g. the bang-bang solution) is drawn in a lighter line, with a
legend naming both. Figures are drawn on matplotlib's Agg canvas directly (no pyplot, no display,
no global backend switch).
"""

from __future__ import annotations

import logging
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from ...results.analysis import contact_phase, first_below
from ...results.stick import fig_stick_figures
from ...trajectory import Trajectory
from .summary import (
    JOINTS,
    PAPER,
    PAPER_ZERO_PERCENT_BW,
    SUBJECTS,
    derived_signals,
)

log = logging.getLogger("musclesim.tasks.cmj.plots")

FIGURES = ("fig5_joint_angles.png", "fig6_ground_forces.png", "fig7_excitations.png",
           "fig8_com.png", "fig_stick_figures.png")
STYLES = ({"color": "black", "lw": 2.0, "alpha": 1.0},
          {"color": "tab:blue", "lw": 1.3, "alpha": 0.6})
SUBJECT_SHADE = {"color": "tab:orange", "alpha": 0.18, "lw": 0}
XLABEL = "ground contact time (%)  [0 % = standing start, 100 % = lift-off]"
MUSCLE_TITLES = {"SOL": "soleus (SOL)", "GAS": "gastrocnemius (GAS)",
                 "OPF": "other plantarflexors (OPF)", "TA": "tibialis anterior (TA)",
                 "VAS": "vasti (VAS)", "RF": "rectus femoris (RF)", "HAMS": "hamstrings (HAMS)",
                 "GMAX": "gluteus maximus (GMAX)"}


@dataclass(frozen=True)
class Curve:
    """One jump to draw: its contact phase, derived signals and legend label."""

    label: str
    traj: Trajectory
    signals: dict[str, np.ndarray]

    @property
    def pct(self) -> np.ndarray:
        return self.signals["percent_contact"]

    @property
    def zero_percent_paper(self) -> float | None:
        """Percent of contact at which F_v first falls to 95 % BW (the subjects' 0 %)."""
        t95 = first_below(self.traj.t, self.signals["grf/vertical_bw"], PAPER_ZERO_PERCENT_BW)
        if t95 is None:
            return None
        return float(np.interp(t95, self.traj.t, self.pct))


def make_curve(model, traj: Trajectory, label: str) -> Curve:
    """The contact phase of ``traj`` with its derived signals."""
    ct = contact_phase(traj)
    return Curve(label, ct, derived_signals(model, ct))


def _figure(rows: int, cols: int = 1, *, height: float = 2.4, width: float = 7.0):
    fig = Figure(figsize=(width, 0.6 + height * rows), layout="constrained")
    FigureCanvasAgg(fig)
    axes = fig.subplots(rows, cols, sharex=True, squeeze=False)
    return fig, axes


def _lines(ax, curves: Sequence[Curve], y_of, *, linestyle: str = "-", label: bool = True):
    for c, st in zip(curves, STYLES, strict=False):
        ax.plot(c.pct, y_of(c), linestyle=linestyle, label=c.label if label else None, **st)


def _finish(fig, axes, curves: Sequence[Curve], title: str, path: Path) -> Path:
    z = curves[0].zero_percent_paper
    for ax in np.ravel(axes):
        ax.set_xlim(0.0, 100.0)
        ax.grid(alpha=0.3, lw=0.5)
        if z is not None:
            ax.axvline(z, color="grey", lw=0.8, ls=":")
    for ax in axes[-1]:
        ax.set_xlabel(XLABEL, fontsize=8)
    note = "" if z is None else \
        f"; dotted vertical: F_v = 95 % BW at {z:.0f} % (the paper's subjects' 0 %)"
    fig.suptitle(f"{title}\n{curves[0].label}{note}", fontsize=9)
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    log.info("wrote %s", path)
    return path


def fig5_joint_angles(curves: Sequence[Curve], path: str | Path, *,
                      ranges: dict[str, tuple[float, float]] | None = None) -> Path:
    """Fig. 5: anatomical ankle, knee and hip angles (deg) over the contact phase; ``ranges``
    (:meth:`musclesim.model.model.Model.anatomical_ranges`, rad) are drawn as the joints'
    admissible band."""
    fig, axes = _figure(3)
    for ax, j in zip(axes[:, 0], JOINTS, strict=True):
        _lines(ax, curves, lambda c, j=j: c.signals[f"angle/{j}_deg"])
        ax.axhline(180.0, color="grey", lw=0.8, ls="--", label="full extension (180°)")
        if ranges is not None and j in ranges:
            lo, hi = np.degrees(ranges[j])
            for v in (lo, hi):
                ax.axhline(v, color="tab:red", lw=0.9, ls="-.",
                           label="joint range (URDF)" if v == lo else None)
        ax.set_ylabel(f"{j} angle (deg)")
    axes[0, 0].legend(fontsize=7, loc="best")
    return _finish(fig, axes, curves, "Joint angles (cf. paper Fig. 5)", Path(path))


def _paper_peaks(ax, field: str, value: str) -> None:
    """The paper's model peaks of ``field`` (Eq. 32 dashed, Eq. 31 dash-dotted) as lines."""
    for key, ls in (("parameter_optimization_eq32", "--"), ("bang_bang_eq31", "-.")):
        v = PAPER[key][field]
        ax.axhline(v, color="tab:red", lw=0.8, ls=ls,
                   label=f"paper's model peak {value.format(v=v)} "
                         f"({'Eq. 32' if '32' in key else 'Eq. 31'})")


def fig6_ground_forces(curves: Sequence[Curve], path: str | Path) -> Path:
    """Fig. 6: vertical and fore-aft ground reaction force (body weights)."""
    fig, axes = _figure(2, height=2.8)
    lo, hi = SUBJECTS["peak_vertical_grf_bw"]
    ax = axes[0, 0]
    ax.axhspan(lo, hi, **SUBJECT_SHADE, label=f"subjects' peak range {lo}–{hi} BW")
    _paper_peaks(ax, "peak_vertical_grf_bw", "{v} BW")
    ax.axhline(1.0, color="grey", lw=0.6)
    _lines(ax, curves, lambda c: c.signals["grf/vertical_bw"])
    ax.set_ylabel("vertical GRF (body weights)")
    ax.legend(fontsize=7, loc="upper left")
    ax = axes[1, 0]
    b = SUBJECTS["peak_fore_aft_grf_bw_below"]
    ax.axhspan(-b, b, **SUBJECT_SHADE, label=f"paper's model and subjects: |F_h| < {b} BW")
    ax.axhline(0.0, color="grey", lw=0.6)
    _lines(ax, curves, lambda c: c.signals["grf/fore_aft_bw"])
    ax.set_ylabel("fore-aft GRF (body weights)")
    ax.legend(fontsize=7, loc="upper left")
    return _finish(fig, axes, curves, "Ground reaction force (cf. paper Fig. 6)", Path(path))


def fig7_excitations(curves: Sequence[Curve], path: str | Path,
                     muscles: Sequence[str] | None = None) -> Path:
    """Fig. 7: excitation (solid) and activation (dashed) of each muscle, one panel each."""
    muscles = list(muscles) if muscles is not None else \
        [n.split("/", 1)[1] for n in curves[0].traj.control_names]
    ncol = 2
    nrow = int(np.ceil(len(muscles) / ncol))
    fig, axes = _figure(nrow, ncol, height=1.7, width=9.0)
    for k, ax in enumerate(axes.ravel()):
        if k >= len(muscles):
            ax.set_visible(False)
            continue
        m = muscles[k]
        _lines(ax, curves, lambda c, m=m: c.traj[f"excitation/{m}"])
        _lines(ax, curves, lambda c, m=m: c.traj[f"activation/{m}"], linestyle="--",
               label=False)
        ax.set_ylim(-0.03, 1.08)
        ax.set_title(MUSCLE_TITLES.get(m, m), fontsize=8, pad=2)
        if k % ncol == 0:
            ax.set_ylabel("u, a (0–1)", fontsize=8)
    first = axes[0, 0]
    first.plot([], [], color="grey", ls="-", label="excitation u")
    first.plot([], [], color="grey", ls="--", label="activation a")
    handles, labels = first.get_legend_handles_labels()
    fig.legend(handles, labels, loc="outside lower center", ncol=len(labels), fontsize=7)
    return _finish(fig, axes, curves, "Muscle excitations and activations (cf. paper Fig. 7)",
                   Path(path))


def fig8_com(curves: Sequence[Curve], path: str | Path) -> Path:
    """Fig. 8: COM vertical acceleration (m/s²), velocity (m/s), displacement from standing (m)."""
    fig, axes = _figure(3)
    ax = axes[0, 0]
    mean = SUBJECTS["peak_com_vertical_acceleration_ms2_mean"]
    ax.axhline(mean, **{**SUBJECT_SHADE, "alpha": 0.9, "lw": 2.5},
               label=f"subjects' mean peak {mean:g} m/s²")
    _paper_peaks(ax, "peak_com_vertical_acceleration_ms2", "{v:g} m/s²")
    ax.axhline(0.0, color="grey", lw=0.6)
    _lines(ax, curves, lambda c: c.signals["com/az_ms2"])
    ax.set_ylabel("(a) vertical acc. (m/s²)")
    ax.legend(fontsize=7, loc="upper left")
    ax = axes[1, 0]
    ax.axhline(0.0, color="grey", lw=0.6)
    _lines(ax, curves, lambda c: c.signals["com/vz_ms"])
    ax.set_ylabel("(b) vertical vel. (m/s)")
    ax = axes[2, 0]
    ax.axhline(0.0, color="grey", lw=0.6, label="standing")
    _lines(ax, curves, lambda c: c.signals["com/z_from_standing_m"])
    ax.set_ylabel("(c) vertical disp. (m)")
    ax.legend(fontsize=7, loc="upper left")
    return _finish(fig, axes, curves, "Centre of mass (cf. paper Fig. 8)", Path(path))


# --- stick figures -----------------------------------------------------------------------------


def write_figures(model, traj: Trajectory, out_dir: str | Path, *,
                  label: str = "this model",
                  comparison: tuple[Trajectory, str] | None = None) -> dict[str, Path]:
    """Write the PNGs of :data:`FIGURES` into ``out_dir``; ``comparison`` = (trajectory, label),
    drawn lighter in Figs. 5–8 (the stick figures show ``traj`` only).

    Returns the paths by figure name (``fig5_joint_angles`` ... ``fig_stick_figures``).
    """
    out_dir = Path(out_dir)
    curves = [make_curve(model, traj, label)]
    if comparison is not None:
        curves.append(make_curve(model, comparison[0], comparison[1]))
    ranges = model.anatomical_ranges()
    makers = (lambda c, p: fig5_joint_angles(c, p, ranges=ranges), fig6_ground_forces,
              fig7_excitations, fig8_com)
    paths = {name.removesuffix(".png"): make(curves, out_dir / name)
             for name, make in zip(FIGURES[:4], makers, strict=True)}
    stick = FIGURES[4]
    paths[stick.removesuffix(".png")] = fig_stick_figures(model, traj, out_dir / stick,
                                                          label=label, phase="contact",
                                                          title="standing to lift-off")
    return paths
