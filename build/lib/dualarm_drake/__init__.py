"""dualarm_drake: a Drake reproduction of Liu et al. 2021 (Sensors 21, 4653), dual-arm MSMIC."""

__version__ = "0.1.0"
