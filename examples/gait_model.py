"""A real OpenSim model: gait10dof18musc standing on contact spheres, simulated 0.5 s, pushed,
and squatting with least effort (Radau collocation), audited, written to results/gait_model/
with meshcat replays. ``python examples/gait_model.py --help`` for the options."""

import sys

from musclesim.tasks.gait_model.run import main

if __name__ == "__main__":
    sys.exit(main())
