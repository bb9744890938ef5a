"""The paper's quadrotor dynamics, integrated by a hand-written scalar RK4 (fast enough for 100x real time).

State (paper frame: x north, y west, z up; Euler angles phi, theta, psi; the model uses Euler rates as
body rates), 12 floats in this order::

    x, y, z, phi, theta, psi, vx, vy, vz, dphi, dtheta, dpsi      [m, rad, m/s, rad/s]

Equations (REFERENCE §2), with gust terms added to the angular accelerations and to z''::

    phi''   = theta' psi' (Jy - Jz)/Jx + l/Jx u2 + g_phi
    theta'' = phi' psi' (Jz - Jx)/Jy + l/Jy u3 + g_theta
    psi''   = phi' theta' (Jx - Jy)/Jz + u4/Jz + g_psi
    x''     = u1/m (cos phi sin theta cos psi + sin phi sin psi)
    y''     = u1/m (cos phi sin theta sin psi - sin phi cos psi)
    z''     = u1/m cos phi cos theta - g + g_z

Inputs are held constant over a step. Ground contact: the vehicle cannot go below z = 0; while it rests there
(specific vertical force not positive) every velocity is zero and the attitude is frozen.
"""

from __future__ import annotations

from math import cos, sin

from .airframe import Airframe

__all__ = ["STATE_NAMES", "Plant", "derivative"]

STATE_NAMES = ("x", "y", "z", "phi", "theta", "psi", "vx", "vy", "vz", "dphi", "dtheta", "dpsi")


def derivative(
    s: list[float],
    u: tuple[float, float, float, float],
    af: Airframe,
    mass_kg: float,
    gust: tuple[float, ...],
    inertia_factor: float = 1.0,
) -> list[float]:
    """Reference (slow, readable) right-hand side, used to test the RK4 against scipy. gust = 4 values.

    ``inertia_factor`` multiplies Jx, Jy and Jz (see :meth:`Plant.scale_inertia`)."""
    _, _, _, ph, th, ps, vx, vy, vz, dph, dth, dps = s
    u1, u2, u3, u4 = u
    f = inertia_factor
    jx, jy, jz, ell = f * af.jx_kg_m2, f * af.jy_kg_m2, f * af.jz_kg_m2, af.arm_length_m
    t = u1 / mass_kg
    return [
        vx,
        vy,
        vz,
        dph,
        dth,
        dps,
        t * (cos(ph) * sin(th) * cos(ps) + sin(ph) * sin(ps)),
        t * (cos(ph) * sin(th) * sin(ps) - sin(ph) * cos(ps)),
        t * cos(ph) * cos(th) - af.gravity_m_s2 + gust[3],
        dth * dps * (jy - jz) / jx + ell / jx * u2 + gust[0],
        dph * dps * (jz - jx) / jy + ell / jy * u3 + gust[1],
        dph * dth * (jx - jy) / jz + u4 / jz + gust[2],
    ]


class Plant:
    """12-state rigid body. `s` is the state list (see module doc); `on_ground` the contact flag."""

    __slots__ = ("_af", "_cx", "_cy", "_cz", "_g", "_kx", "_ky", "_kz", "inertia_factor", "on_ground", "s")

    def __init__(self, af: Airframe) -> None:
        self._af = af
        self._cx = (af.jy_kg_m2 - af.jz_kg_m2) / af.jx_kg_m2
        self._cy = (af.jz_kg_m2 - af.jx_kg_m2) / af.jy_kg_m2
        self._cz = (af.jx_kg_m2 - af.jy_kg_m2) / af.jz_kg_m2
        self._g = af.gravity_m_s2
        self.inertia_factor = 1.0
        self._kx = self._ky = self._kz = 0.0
        self.scale_inertia(1.0)
        self.s = [0.0] * 12
        self.on_ground = True

    def scale_inertia(self, factor: float) -> None:
        """Jx, Jy, Jz = ``factor`` times the airframe's (an added payload distributed like the airframe).

        The gyroscopic ratios (Jy - Jz) / Jx ... do not change under a common factor; the torque gains
        l / Jx, l / Jy, 1 / Jz divide by it.
        """
        if not factor > 0.0:
            raise ValueError(f"inertia factor {factor!r} must be positive")
        af = self._af
        self.inertia_factor = factor
        self._kx = af.arm_length_m / (factor * af.jx_kg_m2)
        self._ky = af.arm_length_m / (factor * af.jy_kg_m2)
        self._kz = 1.0 / (factor * af.jz_kg_m2)

    def step(
        self,
        h: float,
        u1: float,
        u2: float,
        u3: float,
        u4: float,
        mass_kg: float,
        g_phi: float = 0.0,
        g_theta: float = 0.0,
        g_psi: float = 0.0,
        g_z: float = 0.0,
    ) -> None:
        """Advance by `h` seconds with forces u1 [N], u2, u3 [N], u4 [N m] and gust accelerations held."""
        x, y, z, ph, th, ps, vx, vy, vz, dph, dth, dps = self.s
        t = u1 / mass_kg
        g = self._g
        if self.on_ground and t * cos(ph) * cos(th) - g + g_z <= 0.0:
            return  # resting on the ground: nothing moves
        cx, cy, cz = self._cx, self._cy, self._cz
        bx = self._kx * u2 + g_phi
        by = self._ky * u3 + g_theta
        bz = self._kz * u4 + g_psi
        gz = g_z - g
        hh = 0.5 * h

        # k1 (at the state): angle derivatives are the rates, linear accel depends on the angles only.
        a1p = dth * dps * cx + bx
        a1t = dph * dps * cy + by
        a1s = dph * dth * cz + bz
        cph, sph, cth, sth, cps, sps = cos(ph), sin(ph), cos(th), sin(th), cos(ps), sin(ps)
        l1x = t * (cph * sth * cps + sph * sps)
        l1y = t * (cph * sth * sps - sph * cps)
        l1z = t * cph * cth + gz
        # k2
        p2, t2, s2 = ph + hh * dph, th + hh * dth, ps + hh * dps
        r2p, r2t, r2s = dph + hh * a1p, dth + hh * a1t, dps + hh * a1s
        a2p = r2t * r2s * cx + bx
        a2t = r2p * r2s * cy + by
        a2s = r2p * r2t * cz + bz
        cph, sph, cth, sth, cps, sps = cos(p2), sin(p2), cos(t2), sin(t2), cos(s2), sin(s2)
        l2x = t * (cph * sth * cps + sph * sps)
        l2y = t * (cph * sth * sps - sph * cps)
        l2z = t * cph * cth + gz
        # k3
        p3, t3, s3 = ph + hh * r2p, th + hh * r2t, ps + hh * r2s
        r3p, r3t, r3s = dph + hh * a2p, dth + hh * a2t, dps + hh * a2s
        a3p = r3t * r3s * cx + bx
        a3t = r3p * r3s * cy + by
        a3s = r3p * r3t * cz + bz
        cph, sph, cth, sth, cps, sps = cos(p3), sin(p3), cos(t3), sin(t3), cos(s3), sin(s3)
        l3x = t * (cph * sth * cps + sph * sps)
        l3y = t * (cph * sth * sps - sph * cps)
        l3z = t * cph * cth + gz
        # k4
        p4, t4, s4 = ph + h * r3p, th + h * r3t, ps + h * r3s
        r4p, r4t, r4s = dph + h * a3p, dth + h * a3t, dps + h * a3s
        a4p = r4t * r4s * cx + bx
        a4t = r4p * r4s * cy + by
        a4s = r4p * r4t * cz + bz
        cph, sph, cth, sth, cps, sps = cos(p4), sin(p4), cos(t4), sin(t4), cos(s4), sin(s4)
        l4x = t * (cph * sth * cps + sph * sps)
        l4y = t * (cph * sth * sps - sph * cps)
        l4z = t * cph * cth + gz

        h6 = h / 6.0
        # Positions: derivative is velocity, whose stages are v + c h l_k.
        x += h * vx + h * h6 * (l1x + l2x + l3x)
        y += h * vy + h * h6 * (l1y + l2y + l3y)
        z += h * vz + h * h6 * (l1z + l2z + l3z)
        ph += h6 * (dph + 2.0 * r2p + 2.0 * r3p + r4p)
        th += h6 * (dth + 2.0 * r2t + 2.0 * r3t + r4t)
        ps += h6 * (dps + 2.0 * r2s + 2.0 * r3s + r4s)
        vx += h6 * (l1x + 2.0 * l2x + 2.0 * l3x + l4x)
        vy += h6 * (l1y + 2.0 * l2y + 2.0 * l3y + l4y)
        vz += h6 * (l1z + 2.0 * l2z + 2.0 * l3z + l4z)
        dph += h6 * (a1p + 2.0 * a2p + 2.0 * a3p + a4p)
        dth += h6 * (a1t + 2.0 * a2t + 2.0 * a3t + a4t)
        dps += h6 * (a1s + 2.0 * a2s + 2.0 * a3s + a4s)
        if z <= 0.0 and vz <= 0.0:
            # Touch-down (or still resting): stop on the ground.
            self.s = [x, y, 0.0, ph, th, ps, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0]
            self.on_ground = True
            return
        self.on_ground = False
        self.s = [x, y, z, ph, th, ps, vx, vy, vz, dph, dth, dps]
