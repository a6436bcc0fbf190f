"""The desired object path (eq. 38 with the quintic timing of §5), compiled.

The same functions serve the controller's trajectory block each tick (``control.kernels``)
and the checks and analyses that sample the path in Python (reach, the friction grasp's
worst acceleration).
"""

from __future__ import annotations

import numba as nb
import numpy as np


@nb.njit(cache=True)
def quintic(t: float, T: float) -> tuple[float, float, float]:
    """s(t), ds, dds of the rest-to-rest quintic 10 u^3 - 15 u^4 + 6 u^5, u = t / T."""
    if t <= 0.0:
        return 0.0, 0.0, 0.0
    if t >= T:
        return 1.0, 0.0, 0.0
    u = t / T
    s = u ** 3 * (10.0 - 15.0 * u + 6.0 * u * u)
    ds = 30.0 * u * u * (1.0 - u) ** 2 / T
    dds = 60.0 * u * (1.0 - u) * (1.0 - 2.0 * u) / T ** 2
    return s, ds, dds


@nb.njit(cache=True)
def circle_motion(t: float, p0: np.ndarray, radius: float, T: float, out: np.ndarray) -> None:
    """Eq. 38 shifted to start at p0: p = c + r [cos th, sin th, 0], c = p0 - [r, 0, 0],
    theta(t) = 2 pi quintic(t, T); position, velocity, acceleration into out (9)."""
    s, ds, dds = quintic(t, T)
    th, dth, ddth = 2 * np.pi * s, 2 * np.pi * ds, 2 * np.pi * dds
    c, sn = np.cos(th), np.sin(th)
    out[0] = p0[0] - radius + radius * c
    out[1] = p0[1] + radius * sn
    out[2] = p0[2]
    out[3] = -radius * dth * sn
    out[4] = radius * dth * c
    out[5] = 0.0
    out[6] = radius * (-ddth * sn - dth * dth * c)
    out[7] = radius * (ddth * c - dth * dth * sn)
    out[8] = 0.0


def circle_point(
    t: float, p0: np.ndarray, radius: float, T: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Eq. 38 shifted to start at p0 (``circle_motion``): position, velocity and
    acceleration at ``t``."""
    out = np.empty(9)
    circle_motion(float(t), np.asarray(p0, float), float(radius), float(T), out)
    return out[0:3], out[3:6], out[6:9]
