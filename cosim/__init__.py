"""SUMO co-simulation: the stepping loop, hazards, drivers, recording, Rerun and the CLI.

`cosim` owns SUMO. It imports `risk` and `predictor`; neither imports it.
"""

__version__ = "0.1.0"
