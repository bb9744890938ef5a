"""Rotor allocation (paper eq. 2, usual sign of u4), saturation and optional first-order motor lag.

Rotor layout ("+" frame, paper numbering): 1 front, 2 right, 3 rear, 4 left; 1 and 3 spin one way, 2 and 4
the other, so that::

    u1 = b (O1^2 + O2^2 + O3^2 + O4^2)    u2 = b (O4^2 - O2^2)    u3 = b (O3^2 - O1^2)
    u4 = d (O2^2 + O4^2 - O1^2 - O3^2)
"""

from __future__ import annotations

from math import exp, sqrt

from .airframe import Airframe

__all__ = ["Motors", "allocate", "forces"]


def allocate(
    u1: float, u2: float, u3: float, u4: float, b: float, d: float
) -> tuple[float, float, float, float]:
    """Inverse of eq. 2: squared rotor speeds [rad^2/s^2] (unclipped) for forces u [N, N, N, N m]."""
    t = u1 / (4.0 * b)
    y = u4 / (4.0 * d)
    return (t - u3 / (2.0 * b) - y, t - u2 / (2.0 * b) + y, t + u3 / (2.0 * b) - y, t + u2 / (2.0 * b) + y)


def forces(
    w1: float, w2: float, w3: float, w4: float, b: float, d: float
) -> tuple[float, float, float, float]:
    """Eq. 2: forces (u1, u2, u3 [N], u4 [N m]) from squared rotor speeds."""
    return (b * (w1 + w2 + w3 + w4), b * (w4 - w2), b * (w3 - w1), d * (w2 + w4 - w1 - w3))


class Motors:
    """Turns demanded forces into the forces the rotors actually give (clipped, lagged)."""

    __slots__ = (
        "_alpha",
        "_b",
        "_d",
        "_h",
        "omega",
        "omega_max",
        "omega_min",
        "tau_s",
        "u",
        "w2_max",
        "w2_min",
    )

    def __init__(self, af: Airframe) -> None:
        self._b = af.thrust_coeff_n_s2
        self._d = af.drag_coeff_n_m_s2
        self.omega_max = af.omega_max_rad_s
        self.omega_min = af.omega_min_rad_s
        self.w2_max = self.omega_max**2
        self.w2_min = self.omega_min**2
        self.tau_s = af.motor_tau_s
        self._alpha = -1.0  # cached lag factor for the last step size
        self._h = 0.0
        self.omega = [0.0, 0.0, 0.0, 0.0]  # actual rotor speeds [rad/s]
        self.u = (0.0, 0.0, 0.0, 0.0)  # actual forces

    def command(
        self, u1: float, u2: float, u3: float, u4: float, armed: bool
    ) -> tuple[float, float, float, float]:
        """Clipped squared speed demand; all zero when disarmed."""
        if not armed:
            return (0.0, 0.0, 0.0, 0.0)
        lo, hi = self.w2_min, self.w2_max
        w = allocate(u1, u2, u3, u4, self._b, self._d)
        return (
            lo if w[0] < lo else hi if w[0] > hi else w[0],
            lo if w[1] < lo else hi if w[1] > hi else w[1],
            lo if w[2] < lo else hi if w[2] > hi else w[2],
            lo if w[3] < lo else hi if w[3] > hi else w[3],
        )

    def set_demand(self, w2: tuple[float, float, float, float]) -> None:
        """Without lag the rotors follow the demand at once."""
        self.omega = [sqrt(w2[0]), sqrt(w2[1]), sqrt(w2[2]), sqrt(w2[3])]
        self.u = forces(w2[0], w2[1], w2[2], w2[3], self._b, self._d)

    def lag_step(self, w2: tuple[float, float, float, float], h: float) -> None:
        """Exact first-order lag of Omega toward sqrt(demand) over a step h (demand held)."""
        if self._alpha < 0.0 or h != self._h:
            self._h = h
            self._alpha = 1.0 - exp(-h / self.tau_s)
        a = self._alpha
        o = self.omega
        for i in range(4):
            o[i] += a * (sqrt(w2[i]) - o[i])
        self.u = forces(o[0] ** 2, o[1] ** 2, o[2] ** 2, o[3] ** 2, self._b, self._d)
