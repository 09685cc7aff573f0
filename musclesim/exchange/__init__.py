"""Model and motion exchange with OpenSim 4 (``.osim`` models, ``.mot``/``.sto`` files).

* :func:`export_osim` (``Model.to_osim``, ``musclesim export-osim``): a musclesim model as an
  OpenSim 4 model file (:mod:`.osim_export`).
* :func:`load_osim` (``musclesim.load_model("x.osim")``) and :func:`convert_osim`: read the
  OpenSim subset musclesim exports back into a model (:mod:`.osim_import`).
* :func:`read_osim_skeleton`: the body and joint tree of any OpenSim 4 model (CustomJoints,
  couplers, welds, floating bases) as a ``pin.Model`` with its coupled coordinates, for
  :mod:`musclesim.multibody` (:mod:`.osim_skeleton`); :func:`read_osim_paths`: every muscle's
  path on it (path, conditional and moving points: lengths and moment arms, :mod:`.osim_paths`);
  :func:`read_osim_muscles`: Millard2012 and Thelen2003 muscles with their static equilibrium
  (:mod:`.osim_muscles`); :func:`read_osim_contacts` / :func:`sphere_contact_forces`: contact
  spheres on its bodies and their generalised forces (:mod:`.osim_contact`);
  :class:`OsimSystem`: all of these (plus added spheres and :class:`CoordinateActuator` s) as
  the model's equations of motion xdot = f(x, u) for any ``musclesim.ocp.Problem``
  (:mod:`.osim_system`).
* :func:`write_motion`, :func:`write_states`: a trajectory as an OpenSim motion file (degrees)
  and an OpenSim 4 states file (:mod:`.osim_files`); :func:`write_moco_trajectory`: its states
  and controls as a file ``opensim.MocoTrajectory`` reads (:mod:`.moco`).
* :func:`~.opensim_oracle.opensim_evaluate`: evaluate a model file in OpenSim itself, in a
  child process (the tests' oracle).

These modules write and read the XML and text formats themselves: none imports ``opensim``.
Keep it that way in any process that uses casadi: the ``opensim`` 4.6 and ``casadi`` 3.8
wheels bundle incompatible builds of the same ``libcasadi.so.3.7``, and importing one after
the other fails (see :mod:`.opensim_oracle`). ``pip install 'musclesim[opensim]'`` installs
OpenSim for the oracle tests.
"""

from .moco import write_moco_trajectory
from .osim_contact import SphereContact, read_osim_contacts, sphere_contact_forces
from .osim_export import export_osim
from .osim_files import state_labels, write_motion, write_states
from .osim_import import convert_osim, load_osim
from .osim_muscles import OsimMuscles, read_osim_muscles
from .osim_paths import OsimPaths, read_osim_paths
from .osim_skeleton import OsimSkeleton, read_osim_skeleton
from .osim_system import CoordinateActuator, OsimSystem, StaticEquilibrium

__all__ = ["CoordinateActuator", "OsimMuscles", "OsimPaths", "OsimSkeleton", "OsimSystem",
           "SphereContact", "StaticEquilibrium", "convert_osim",
           "export_osim", "load_osim", "read_osim_contacts", "read_osim_muscles",
           "read_osim_paths", "read_osim_skeleton", "sphere_contact_forces", "state_labels",
           "write_moco_trajectory", "write_motion", "write_states"]
