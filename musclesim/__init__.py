"""musclesim: predictive simulation and optimal control of musculoskeletal systems.

Pandy, Anderson & Hull (1992) and beyond::

    import musclesim as ms
    model = ms.load_model()              # the shipped four-segment, eight-muscle jumper
    x0 = model.standing_state()          # the paper's static standing procedure
    traj = ms.simulate(model, x0, 0.05, t_final=0.5)
"""

from .errors import EquilibriumError, IntegrationError, ModelFileError, MusclesimError
from .integrate.simulate import simulate
from .model.model import Model, load_model
from .trajectory import Trajectory

__all__ = [
    "EquilibriumError",
    "IntegrationError",
    "Model",
    "ModelFileError",
    "MusclesimError",
    "Trajectory",
    "load_model",
    "simulate",
]
__version__ = "0.1.0"
