"""Metabolic energy rate of the muscles, W: Umberger, Gerritsen & Martin (2003), or Bhargava,
Pandy & Anderson (2004).

**Umberger et al. (2003)** [Comput Methods Biomech Biomed Engin 6:99-111], per kg of muscle,
with l~ = l_M / lM0, v~ = v_M / lM0 (in lM0/s: *their* normalisation, not v_M/(vmax lM0)),
F_iso = f_L(l~) (the active force-length curve, :func:`musclesim.model.curves.active_force_length`),
f = the muscle's fast-twitch fraction (0..1) and A the activation scaling below:

    activation + maintenance  h_AM = S (128 f + 25) A^0.6          l~ <= 1
                                   = S (128 f + 25) A^0.6 (0.4 + 0.6 F_iso)   l~ > 1
    shortening (v~ <= 0)      h_SL = S A^2 [(1 - f) alpha_ST min(-v~, vmax_ST) + f alpha_FT (-v~)]
    lengthening (v~ > 0)      h_SL = S A alpha_L v~
                              (h_SL times F_iso where l~ > 1)
    heat                      h = max(h_AM + h_SL, 1 W/kg)
    mechanical work rate      w = -F_CE v_M / m               (negative work included)
    total                     E = m (h + w)   [W]

with 128 f + 25 = 1.28 %FT + 25 W/kg; alpha_ST = 100 / vmax_ST, alpha_FT = 153 / vmax_FT,
alpha_L = 4 alpha_ST (W/kg per lM0/s); vmax_FT = the muscle's vmax (10 lM0/s,
assets/README.md §4) and vmax_ST = vmax_FT / 2.5; the slow-twitch shortening heat is capped at
its value at vmax_ST (alpha_ST vmax_ST = 100 W/kg); S = 1.5 for primarily aerobic work
(1.0 for anaerobic, ``aerobic_factor``); the floor of 1 W/kg on the heat rate is from p. 104 of
the paper. These constants and the ordering of cap, F_iso factor and floor follow the
implementation in opensim-core ``Umberger2010MuscleMetabolicsProbe`` with its
``include_negative_mechanical_work`` (the 2003 model) switched on, and the authors' Fortran
routine as transcribed in GaitSym's ``UGMMuscle.cpp``.

**Which activation** (Umberger et al. 2003): heat rises with the excitation and decays more
slowly than it, so the model uses A = u where u > a and A = (u + a)/2 where u <= a, i.e.
A = max(u, (u + a)/2), with u the excitation (the control) and a the activation (the state).
Activation a alone enters F_CE (through the tendon-force state).

**Bhargava et al. (2004)** [J Biomech 37:81-88], W per muscle, recruitment by excitation
u_ST = sin(pi u / 2), u_FT = 1 - cos(pi u / 2), r = 1 - f:

    activation   A_dot = m phi [40 r u_ST + 133 (1 - r) u_FT]          (phi = 1)
    maintenance  M_dot = m g(l~) [74 r u_ST + 111 (1 - r) u_FT]
    shortening   S_dot = -alpha v_M, alpha = 0.16 a F_iso F0 + 0.18 F_M (v_M <= 0),
                                     alpha = 0.157 F_M (v_M > 0)
    work         W_dot = -F_CE v_M                                   (negative work included)
    total        E = max(A_dot + M_dot + S_dot, m * 1 W/kg) + W_dot

with g(l~) the piecewise-linear curve through (0, 0.5), (0.5, 0.5), (1, 1), (1.5, 0), (2, 0)
and phi = 1 (the decay of activation heat with stimulation time left out), both as in
opensim-core ``Bhargava2004MuscleMetabolicsProbe`` (its force-dependent shortening constant).

**Muscle mass** (both models): m = PCSA rho lM0 with PCSA = F0 / sigma, sigma = 0.25 MPa and
rho = 1059.7 kg/m^3, the values Umberger et al. (2003) use (and opensim-core's defaults). F0,
lM0 are the per-leg values of ``assets/muscles/muscles.csv`` (assets/README.md §3).

**Fibre types**: ``assets/muscles/fibre_types.csv`` (columns name, fast_twitch_fraction,
source), one row per muscle, each with its source (:func:`load_fibre_types`).

**Both legs**: the rate is ``model.legs`` times the sum over the model's muscles
(:mod:`musclesim.goals.base`), i.e. the whole body's muscles. No basal rate is added.

**v_CE, F_CE**: :func:`musclesim.goals.fibre.fibre_kinematics` (from Eq. 30's own functions).

**Smoothing** (``smoothing=factor``, for collocation; widths *ours*, below): the switches are
written with the backend's ``relu``/``step`` (:mod:`musclesim.model.backend`) of widths
factor x :data:`VELOCITY_WIDTH` (shortening/lengthening at v~ = 0 and the slow-twitch cap),
:data:`LENGTH_WIDTH` (l~ = 1 and the knots of g), :data:`EXCITATION_WIDTH` (max(u, (u+a)/2))
and :data:`HEAT_WIDTH` (the 1 W/kg floor). relu_w differs from max(x, 0) by at most w/2, so
the smoothed rate converges to the exact one as factor -> 0 (``tests/test_goals.py``). A^0.6
needs A > 0: it is, for u >= 0 and a >= a_min / 2 (the state bounds of
:meth:`~musclesim.model.model.Model.state_bounds`).
"""

from __future__ import annotations

import csv
import math
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from ..errors import ModelFileError, MusclesimError, closest
from ..model import curves
from ..model.backend import NP
from .base import Goal, as_input, check_smoothing, is_numpy, muscle_sum, path_state
from .fibre import fibre_kinematics

# --- muscle mass (Umberger et al. 2003) -------------------------------------------------------
SPECIFIC_TENSION = 0.25e6
"""sigma [Pa]: PCSA = F0 / sigma (Umberger et al. 2003; opensim-core's default)."""
MUSCLE_DENSITY = 1059.7
"""rho [kg/m^3]: m = PCSA rho lM0 (Umberger et al. 2003; opensim-core's default)."""

# --- Umberger et al. (2003) ----------------------------------------------------------------
AM_FAST = 128.0
"""Activation+maintenance heat rate per unit fast-twitch fraction [W/kg] (1.28 per %FT)."""
AM_BASE = 25.0
"""Activation+maintenance heat rate of slow-twitch fibre [W/kg]."""
AM_EXPONENT = 0.6
"""A^0.6 scales the activation+maintenance heat."""
AM_DESCENDING = 0.4
"""l~ > 1: h_AM times (0.4 + 0.6 F_iso)."""
SHORTENING_EXPONENT = 2.0
"""A^2 scales the shortening heat (lengthening heat: A^1)."""
SHORTENING_SLOW = 100.0
"""alpha_ST vmax_ST [W/kg] = 4 x 25: slow-twitch shortening heat at vmax_ST (also its cap)."""
SHORTENING_FAST = 153.0
"""alpha_FT vmax_FT [W/kg]: fast-twitch shortening heat at vmax_FT."""
LENGTHENING_FACTOR = 4.0
"""alpha_L = 4 alpha_ST (the 2003 model; Umberger 2010 uses 0.3)."""
FAST_SLOW_VMAX_RATIO = 2.5
"""vmax_ST = vmax_FT / 2.5."""
AEROBIC_FACTOR = 1.5
"""S: 1.5 for primarily aerobic activities, 1.0 for anaerobic (Umberger et al. 2003)."""
MINIMUM_HEAT_RATE = 1.0
"""Floor of the heat rate per muscle [W/kg] (Umberger et al. 2003, p. 104)."""

# --- Bhargava et al. (2004) ----------------------------------------------------------------
ACTIVATION_SLOW, ACTIVATION_FAST = 40.0, 133.0
"""Activation heat constants [W/kg], slow- and fast-twitch (Bhargava et al. 2004)."""
MAINTENANCE_SLOW, MAINTENANCE_FAST = 74.0, 111.0
"""Maintenance heat constants [W/kg], slow- and fast-twitch (Bhargava et al. 2004)."""
SHORTENING_ISO, SHORTENING_FORCE, LENGTHENING_FORCE = 0.16, 0.18, 0.157
"""Shortening heat coefficient alpha = 0.16 F_iso + 0.18 F_M (shortening), 0.157 F_M
(lengthening) (Bhargava et al. 2004)."""
MAINTENANCE_LENGTH_CURVE = ((0.0, 0.5), (0.5, 0.5), (1.0, 1.0), (1.5, 0.0), (2.0, 0.0))
"""g(l~): knots of the piecewise-linear length dependence of maintenance heat (opensim-core's
default curve of Bhargava2004MuscleMetabolicsProbe); constant beyond the end knots."""

# --- smoothing widths (*ours*; only with smoothing=factor) -----------------------------------
VELOCITY_WIDTH = 0.01
"""Width of the v~ = 0 switch and of the slow-twitch cap [lM0/s] (1e-3 of vmax = 10 lM0/s)."""
LENGTH_WIDTH = 1e-3
"""Width of the l~ = 1 switch and of g's knots [-] (as the f_PE kink of the model)."""
EXCITATION_WIDTH = 1e-3
"""Width of A = max(u, (u + a)/2) [-] (against a_min = 0.02)."""
HEAT_WIDTH = 0.01
"""Width of the 1 W/kg heat floor [W/kg]."""

VARIANTS = ("umberger2003", "bhargava2004")


def muscle_mass(F0: Any, lM0: Any, specific_tension: float = SPECIFIC_TENSION,
                density: float = MUSCLE_DENSITY) -> np.ndarray:
    """m = F0 / sigma * rho * lM0 [kg] (Umberger et al. 2003), per muscle."""
    return np.asarray(F0, dtype=float) / specific_tension * density * np.asarray(lM0, float)


def default_fibre_types_file(model: Any) -> Path:
    """``fibre_types.csv`` next to the model's muscle table if there is one, else the shipped
    ``assets/muscles/fibre_types.csv``."""
    here = Path(model.description.muscles_file).parent / "fibre_types.csv"
    if here.is_file():
        return here
    from ..model.description import default_model_file

    return default_model_file().parent / "muscles" / "fibre_types.csv"


def load_fibre_types(file: str | Path, muscle_names: tuple[str, ...]
                     ) -> tuple[np.ndarray, tuple[str, ...]]:
    """Fast-twitch fractions (n,) and their sources for ``muscle_names`` from a CSV table with
    columns ``name, fast_twitch_fraction, source`` (extra rows are ignored).

    Raises ModelFileError naming the file, row and field: missing file or column, a muscle
    without a row, a row twice, a fraction that is not a number in [0, 1], an empty source.
    """
    file = Path(file)
    if not file.is_file():
        raise ModelFileError(str(file), "fibre-type table not found",
                             valid="a CSV file with columns name, fast_twitch_fraction, source")
    columns = ("name", "fast_twitch_fraction", "source")
    with file.open(newline="", encoding="utf-8") as fh:
        reader = csv.reader(fh)
        try:
            header = [h.strip() for h in next(reader)]
        except StopIteration:
            raise ModelFileError(str(file), "the table is empty", row=1) from None
        for c in columns:
            if c not in header:
                raise ModelFileError(str(file), f"missing column '{c}'", row=1, field=c,
                                     valid="columns " + ", ".join(columns))
        idx = {c: header.index(c) for c in columns}
        rows: dict[str, tuple[int, float, str]] = {}
        for lineno, values in enumerate(reader, start=2):
            if not values or all(not v.strip() for v in values) or values[0].startswith("#"):
                continue
            if len(values) != len(header):
                raise ModelFileError(str(file), f"{len(values)} values for {len(header)} "
                                     "columns", row=lineno)
            name = values[idx["name"]].strip()
            if name in rows:
                raise ModelFileError(str(file), f"muscle '{name}' appears twice", row=lineno,
                                     field="name", valid="one row per muscle")
            raw = values[idx["fast_twitch_fraction"]].strip()
            try:
                frac = float(raw)
            except ValueError:
                frac = float("nan")
            if not (math.isfinite(frac) and 0.0 <= frac <= 1.0):
                raise ModelFileError(str(file), f"fast-twitch fraction '{raw}' of muscle "
                                     f"'{name}' is not in [0, 1]", row=lineno,
                                     field="fast_twitch_fraction",
                                     valid="a fraction 0 <= f <= 1 (not a percentage)")
            source = values[idx["source"]].strip()
            if not source:
                raise ModelFileError(str(file), f"muscle '{name}' has no source", row=lineno,
                                     field="source", valid="the publication the value is from")
            rows[name] = (lineno, frac, source)
    missing = [m for m in muscle_names if m not in rows]
    if missing:
        extra = [n for n in rows if n not in muscle_names]
        hint = f" ({closest(missing[0], extra)})" if extra else ""
        raise ModelFileError(str(file), f"no row for muscle(s) {', '.join(missing)}{hint}",
                             field="name",
                             valid="one row for every muscle of the model: "
                             + ", ".join(muscle_names))
    return (np.array([rows[m][1] for m in muscle_names]),
            tuple(rows[m][2] for m in muscle_names))


class MetabolicEnergy(Goal):
    """Metabolic energy rate of the body's muscles [W] (module docstring).

    Parameters
    ----------
    model : Model
    variant : "umberger2003" (default) or "bhargava2004"
    fibre_types : None (``fibre_types.csv`` next to the muscle table, else the shipped one), a
        CSV path, or a mapping muscle name -> fast-twitch fraction
    aerobic_factor : S of Umberger et al. (2003): 1.5 aerobic (default), 1.0 anaerobic
    vmax_fast : vmax_FT [lM0/s], scalar or per muscle; None: the model's vmax
    minimum_heat_rate : heat floor [W/kg] (None: no floor)
    specific_tension, density : sigma [Pa] and rho [kg/m^3] of the muscle mass
    smoothing : None (exact) or a factor > 0 (the smoothed, C2 expression; module docstring)
    """

    unit = "W"

    def __init__(self, model: Any, *, variant: str = "umberger2003",
                 fibre_types: str | Path | Mapping[str, float] | None = None,
                 aerobic_factor: float = AEROBIC_FACTOR, vmax_fast: Any = None,
                 minimum_heat_rate: float | None = MINIMUM_HEAT_RATE,
                 specific_tension: float = SPECIFIC_TENSION, density: float = MUSCLE_DENSITY,
                 smoothing: float | None = None) -> None:
        self.model = model
        self.smoothing = check_smoothing(smoothing, "MetabolicEnergy")
        if variant not in VARIANTS:
            raise MusclesimError(f"MetabolicEnergy: unknown variant '{variant}' "
                                 f"{closest(str(variant), VARIANTS)}; valid: "
                                 + ", ".join(VARIANTS))
        self.variant = variant
        self.name = f"metabolic[{variant}]"
        p = model.muscles
        names = tuple(model.muscle_names)
        if fibre_types is None or isinstance(fibre_types, (str, Path)):
            file = default_fibre_types_file(model) if fibre_types is None else Path(fibre_types)
            self.fast_twitch, self.fibre_type_sources = load_fibre_types(file, names)
        else:
            self.fast_twitch = self._fractions_from_mapping(fibre_types, names)
            self.fibre_type_sources = ("given",) * len(names)
        for label, value in (("aerobic_factor", aerobic_factor),
                             ("specific_tension", specific_tension), ("density", density)):
            if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0):
                raise MusclesimError(f"MetabolicEnergy: {label} must be a finite number > 0, "
                                     f"got {value!r}")
        if minimum_heat_rate is not None and not (
                math.isfinite(float(minimum_heat_rate)) and minimum_heat_rate >= 0):
            raise MusclesimError(f"MetabolicEnergy: minimum_heat_rate must be None or >= 0 "
                                 f"W/kg, got {minimum_heat_rate!r}")
        self.aerobic_factor = float(aerobic_factor)
        self.minimum_heat_rate = None if minimum_heat_rate is None else float(minimum_heat_rate)
        vf = p.vmax if vmax_fast is None else np.broadcast_to(
            np.asarray(vmax_fast, dtype=float), (p.n,)).copy()
        if not np.all(np.isfinite(vf) & (vf > 0)):
            raise MusclesimError(f"MetabolicEnergy: vmax_fast must be > 0 lM0/s, got {vmax_fast!r}")
        self.vmax_fast = np.asarray(vf, dtype=float)
        self.vmax_slow = self.vmax_fast / FAST_SLOW_VMAX_RATIO
        #: muscle mass [kg] per leg (module docstring)
        self.mass = muscle_mass(p.F0, p.lM0, specific_tension, density)
        self.legs = model.legs

    @staticmethod
    def _fractions_from_mapping(fractions: Mapping[str, float], names: tuple[str, ...]
                                ) -> np.ndarray:
        out = []
        for m in names:
            if m not in fractions:
                raise MusclesimError(f"MetabolicEnergy: no fast-twitch fraction for muscle "
                                     f"'{m}'; valid: a mapping with every muscle of the model: "
                                     + ", ".join(names))
            f = float(fractions[m])
            if not (math.isfinite(f) and 0.0 <= f <= 1.0):
                raise MusclesimError(f"MetabolicEnergy: fast-twitch fraction of '{m}' is {f}, "
                                     "valid: 0 <= f <= 1")
            out.append(f)
        return np.array(out)

    # --- per-muscle rates, W per leg ----------------------------------------------------------
    def muscle_rates(self, t: Any, x: Any, u: Any, xp: Any = NP) -> dict[str, Any]:
        """Per-muscle rates [W] of one leg: the components (``activation_maintenance``,
        ``shortening`` for Umberger; ``activation``, ``maintenance``, ``shortening`` for
        Bhargava), ``work``, ``heat_floor`` (what the minimum heat rate adds) and ``total``."""
        del t
        x, u = as_input(x, xp), as_input(u, xp)
        a, F, l_mt, v_mt, x = path_state(self.model, x, xp)
        exc = u  # the excitations, in muscle order
        p = self.model.muscles
        fk = fibre_kinematics(F, l_mt, v_mt, a, p, xp)
        if self.variant == "umberger2003":
            parts = self._umberger(exc, a, fk, p, xp)
        else:
            parts = self._bhargava(exc, a, fk, p, xp)
        heat = sum(parts.values(), 0.0)
        if self.minimum_heat_rate is not None:
            floor = self.minimum_heat_rate * self.mass
            floored = floor + xp.relu(heat - floor, HEAT_WIDTH * self.mass)
            parts["heat_floor"] = floored - heat
            heat = floored
        parts["work"] = -fk.F_CE * fk.v_M
        parts["total"] = heat + parts["work"]
        return parts

    def _umberger(self, u: Any, a: Any, fk: Any, p: Any, xp: Any) -> dict[str, Any]:
        S, f, m = self.aerobic_factor, self.fast_twitch, self.mass
        A = 0.5 * (u + a) + 0.5 * xp.relu(u - a, EXCITATION_WIDTH)  # max(u, (u + a)/2)
        l_n = fk.l_norm
        F_iso = curves.active_force_length(l_n, xp)
        desc = xp.step(l_n - 1.0, LENGTH_WIDTH)  # 1 on the descending limb l~ > 1
        am = S * (AM_FAST * f + AM_BASE) * A ** AM_EXPONENT
        am = am * (1.0 - desc * (1.0 - AM_DESCENDING) * (1.0 - F_iso))
        v = fk.v_M / p.lM0  # lM0/s
        short = xp.relu(-v, VELOCITY_WIDTH)
        longer = xp.relu(v, VELOCITY_WIDTH)
        short_st = short - xp.relu(short - self.vmax_slow, VELOCITY_WIDTH)  # min(-v, vmax_ST)
        alpha_st = SHORTENING_SLOW / self.vmax_slow
        alpha_ft = SHORTENING_FAST / self.vmax_fast
        sh = S * A ** SHORTENING_EXPONENT * ((1.0 - f) * alpha_st * short_st
                                             + f * alpha_ft * short)
        lh = S * A * LENGTHENING_FACTOR * alpha_st * longer
        sl = (sh + lh) * (1.0 - desc * (1.0 - F_iso))
        return {"activation_maintenance": m * am, "shortening": m * sl}

    def _bhargava(self, u: Any, a: Any, fk: Any, p: Any, xp: Any) -> dict[str, Any]:
        m, r = self.mass, 1.0 - self.fast_twitch
        if is_numpy(xp):
            sin, cos = np.sin, np.cos
        else:
            import casadi as ca

            sin, cos = ca.sin, ca.cos
        u_st = sin(0.5 * math.pi * u)
        u_ft = 1.0 - cos(0.5 * math.pi * u)
        act = m * (ACTIVATION_SLOW * r * u_st + ACTIVATION_FAST * (1.0 - r) * u_ft)
        l_n = fk.l_norm
        (x0, g0), *knots = MAINTENANCE_LENGTH_CURVE
        g, slope, prev = g0, 0.0, (x0, g0)
        for xk, gk in knots:  # g = g0 + sum of slope changes x relu(l - knot)
            new = (gk - prev[1]) / (xk - prev[0])
            g = g + (new - slope) * xp.relu(l_n - prev[0], LENGTH_WIDTH)
            slope, prev = new, (xk, gk)
        g = g - slope * xp.relu(l_n - prev[0], LENGTH_WIDTH)  # constant beyond the last knot
        main = m * g * (MAINTENANCE_SLOW * r * u_st + MAINTENANCE_FAST * (1.0 - r) * u_ft)
        F_iso = a * curves.active_force_length(l_n, xp) * p.F0
        w = VELOCITY_WIDTH * p.lM0
        alpha_s = SHORTENING_ISO * F_iso + SHORTENING_FORCE * fk.F_M
        short = alpha_s * xp.relu(-fk.v_M, w) - LENGTHENING_FORCE * fk.F_M * xp.relu(fk.v_M, w)
        return {"activation": act, "maintenance": main, "shortening": short}

    # --- Goal interface -----------------------------------------------------------------------
    def rate(self, t: Any, x: Any, u: Any, xp: Any = NP) -> Any:
        """Metabolic energy rate of the body's muscles [W]."""
        return self.legs * muscle_sum(self.muscle_rates(t, x, u, xp)["total"], xp)

    def parts(self, t: Any, x: Any, u: Any) -> dict[str, np.ndarray]:
        """Per-muscle components [W], both legs (``model.legs`` x one leg's): arrays
        (n_muscles,) (or (B, n_muscles)) by name, the last axis in ``model.muscle_names``
        order; ``total`` sums to :meth:`rate`."""
        return {k: self.legs * np.asarray(v, dtype=float)
                for k, v in self.muscle_rates(t, x, u, NP).items()}
