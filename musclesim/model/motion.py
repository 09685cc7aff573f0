"""A motion from postures: the generic guess a transcription starts from (no solution known).

:func:`keyframe_motion` goes from one state to another in a given time, every state linear in
time (held at the start until ``hold``), a joint named in ``knots`` through its own
(fraction of time, angle) points instead; joint velocities are the slopes of the angles, and
every excitation is one constant level. A collocation method takes the result as its guess
(``DirectCollocation.guess``); it knows the task's postures, not its answer.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import numpy as np

from ..errors import UsageError, closest
from ..trajectory import Trajectory


def keyframe_motion(model, start: np.ndarray, end: np.ndarray, duration: float, *,
                    hold: float = 0.0,
                    knots: Mapping[str, Sequence[tuple[float, float]]] | None = None,
                    excitation: float = 0.2, samples: int = 41) -> Trajectory:
    """States from ``start`` (nx,) at t = 0 to ``end`` at t = ``duration`` (s) (module
    docstring); ``hold`` (fraction of time, 0..1): every state not in ``knots`` stays at its
    start value until then; ``knots``: joint role or name → [(fraction, angle rad), ...],
    strictly inside (0, 1) and increasing; ``excitation``: every control's value, 0..1."""
    x0, x1 = (np.asarray(v, float) for v in (start, end))
    if x0.shape != (model.nx,) or x1.shape != (model.nx,):
        raise UsageError(f"keyframe_motion: start and end must be states of shape "
                         f"({model.nx},), got {x0.shape} and {x1.shape}")
    if not duration > 0.0 or not 0.0 <= hold < 1.0 or samples < 2:
        raise UsageError(f"keyframe_motion: need duration > 0 s, 0 <= hold < 1, samples >= 2; "
                         f"got {duration}, {hold}, {samples}")
    s = np.linspace(0.0, 1.0, samples)
    X = np.array([np.interp(s, [0.0, hold, 1.0], [a, a, b]) for a, b in zip(x0, x1,
                                                                            strict=True)]).T
    names = {**{r: model.joint_index[r] for r in model.description.joints},
             **{j: i for i, j in enumerate(model.joint_names)}}
    for joint, points in (knots or {}).items():
        if joint not in names:
            raise UsageError(f"keyframe_motion: no joint '{joint}' {closest(joint, names)}; "
                             f"valid: {', '.join(names)}")
        f = [p[0] for p in points]
        if any(not 0.0 < a < 1.0 for a in f) or bool(np.any(np.diff(f) <= 0)):
            raise UsageError(f"keyframe_motion: the knots of '{joint}' must lie in (0, 1) in "
                             f"increasing order, got fractions {f}")
        i = names[joint]
        X[:, i] = np.interp(s, [0.0, *f, 1.0], [x0[i], *(p[1] for p in points), x1[i]])
    t = s * duration
    X[:, model.nq:2 * model.nq] = np.gradient(X[:, :model.nq], t, axis=0)
    return Trajectory(t, X, np.full((samples, model.nu), float(excitation)), model.state_names,
                      model.control_names)
