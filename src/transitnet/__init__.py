"""transitnet: design city bus route networks and prove them in simulation.

Pipeline (one sub-package per step, each importing only the steps before it):
data -> network -> sim -> env -> designers -> experiments.
"""

__version__ = "0.1.0"
