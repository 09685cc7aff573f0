"""gait10dof18musc as the study uses it: the file's skeleton, paths and muscles
(:class:`~musclesim.exchange.osim_system.OsimSystem`), plus what the file lacks — four contact
spheres under the feet and an actuator on the lumbar joint, which no muscle crosses.

Our choices, with their reasons (the file's authors give no contact model):

* **Spheres**: a heel sphere of radius 3.5 cm on ``calcn`` (centre 4 cm in front of and 2 cm
  above the calcaneus frame's origin, which sits at the back of the heel, 1.6 cm above the sole
  when standing) and a forefoot sphere of radius 3 cm on ``toes`` (1 cm in front of and 1.5
  cm above the toes frame's origin, the MTP joint): at the default standing posture each
  sphere's lowest point is within 1 mm of the floor, so the foot stands flat.
* **Contact law** (OpenSim's ``SmoothSphereHalfSpaceForce``, the floor y = 0 with +y up as the
  file's gravity): plane-strain modulus E = 3e6 N/m², so that a quarter of body weight (184 N)
  presses a 3 cm sphere 8 mm into the floor (f = (4/3) (E/2^(3/2)) sqrt(R) delta^(3/2): the
  heel pad's compression under standing load is of that order); Hunt-Crossley dissipation 2
  s/m (a bounce of the foot is damped out within a few cycles); Coulomb friction 0.8 static
  and dynamic (shoe on a dry floor), viscous 0.5 s/m, transition speed 0.2 m/s; OpenSim's
  smoothing defaults (c_f 1e-5, b_d 300 /m, b_v 50 s/m) and our Stribeck soft min 0.01.
* **Lumbar actuator**: 200 N m per unit control, control in [-1, 1]; the trunk (34 kg, COM
  ~0.3 m above the lumbar joint) needs ~100 N m when leaning 90°, so 200 N m never limits a
  squat.
* **Anatomical ranges** (for the equilibrium and the squat's path constraints; the file's
  ranges are wide, e.g. ±90° at the ankle): hip −30° to 120° flexion, knee −120° to 0°
  (hyperextension excluded), ankle −40° (plantarflexion) to 30° (dorsiflexion), lumbar −30°
  to 30°, pelvis tilt −45° to 45°: the usual clinical ranges of motion (Kapandji's tables).
"""

from __future__ import annotations

import math
from pathlib import Path

from ...exchange.osim_contact import SphereContact
from ...exchange.osim_system import CoordinateActuator, OsimSystem
from ...model.contact_sphere import ContactSphere, GroundPlane

MODEL_FILE = (Path(__file__).resolve().parents[3] / "assets" / "opensim_models"
              / "gait10dof18musc.osim")
FLOOR = GroundPlane(point=(0.0, 0.0, 0.0), normal=(0.0, 1.0, 0.0))
CONTACT_PARAMETERS = {"stiffness": 3e6, "dissipation": 2.0, "static_friction": 0.8,
                      "dynamic_friction": 0.8, "viscous_friction": 0.5,
                      "transition_velocity": 0.2, "constant_contact_force": 1e-5,
                      "hertz_smoothing": 300.0, "hunt_crossley_smoothing": 50.0,
                      "stribeck_smoothing": 0.01}
#: (sphere, body, centre in the body [m], radius [m])
FOOT_SPHERES = (("heel_r", "calcn_r", (0.04, 0.02, 0.0), 0.035),
                ("forefoot_r", "toes_r", (0.01, 0.015, 0.0), 0.03),
                ("heel_l", "calcn_l", (0.04, 0.02, 0.0), 0.035),
                ("forefoot_l", "toes_l", (0.01, 0.015, 0.0), 0.03))
LUMBAR = CoordinateActuator("lumbar_extension", 200.0)
_DEG = math.pi / 180.0
ANATOMICAL_RANGES = {
    **{f"hip_flexion_{s}": (-30 * _DEG, 120 * _DEG) for s in "rl"},
    **{f"knee_angle_{s}": (-120 * _DEG, 0.0) for s in "rl"},
    **{f"ankle_angle_{s}": (-40 * _DEG, 30 * _DEG) for s in "rl"},
    "lumbar_extension": (-30 * _DEG, 30 * _DEG),
    "pelvis_tilt": (-45 * _DEG, 45 * _DEG),
}


def foot_contacts() -> list[SphereContact]:
    """The four spheres of :data:`FOOT_SPHERES` against :data:`FLOOR`."""
    return [SphereContact(f"contact_{name}",
                          ContactSphere(name=name, frame=body, location=centre, radius=radius,
                                        **CONTACT_PARAMETERS), FLOOR)
            for name, body, centre, radius in FOOT_SPHERES]


def gait_system(path: str | Path = MODEL_FILE, **options) -> OsimSystem:
    """gait10dof18musc with :func:`foot_contacts` and :data:`LUMBAR` (``options`` go to
    :class:`OsimSystem`: ``curves``, ``passive_fiber_forces``, ...)."""
    return OsimSystem(path, contacts=foot_contacts(), actuators=[LUMBAR], **options)
