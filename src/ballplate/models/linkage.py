"""Motor-to-platform linkage (Fig. 3): the driving link d, the coupler l and the platform arm L.

The paper uses the small-angle relation α = (d/L)·θ (eq. 2). :class:`LinkageGeometry` solves the
actual four-bar in the vertical plane of one axis, so the error of eq. (2) can be measured and the
nonlinear and multibody plants use the true kinematics.

Geometry (per axis, origin at the platform pivot, x along the plate, z up): the platform arm ends
at P(α) = L(cos α, sin α); the motor shaft sits at M = (L - d, -l), so at θ = 0 the driving link is
horizontal, its tip A(θ) = M + d(cos θ, sin θ) lies right under P and the coupler |P - A| = l is
vertical. Both angles are zero together, and dα/dθ = d/L there, which is eq. (2).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..params import Params


def linear_platform_angle(theta, p: Params):
    """α = (d/L)·θ  (eq. 2)."""
    return (p.linkage.driving_link / p.platform.lever_arm) * np.asarray(theta)


@dataclass(frozen=True)
class LinkageGeometry:
    """Exact kinematics of the planar four-bar of one axis (see module docstring)."""

    lever_arm: float      # L
    driving_link: float   # d
    coupler: float        # l

    @classmethod
    def from_params(cls, p: Params) -> "LinkageGeometry":
        return cls(p.platform.lever_arm, p.linkage.driving_link, p.linkage.coupler)

    @property
    def motor_shaft(self) -> tuple[float, float]:
        """Position of the motor shaft in the pivot frame (x, z), m."""
        return (self.lever_arm - self.driving_link, -self.coupler)

    def link_tip(self, theta):
        """A(θ): where the driving link meets the coupler, (x, z) in m."""
        mx, mz = self.motor_shaft
        theta = np.asarray(theta, dtype=float)
        return mx + self.driving_link * np.cos(theta), mz + self.driving_link * np.sin(theta)

    def platform_angle(self, theta):
        """α(θ) that closes the loop |P(α) - A(θ)| = l (exact; the branch through α(0) = 0).

        From |P - A|² = l²: A_x cos α + A_z sin α = (L² + |A|² - l²)/(2L) = c, so
        α = atan2(A_z, A_x) + acos(c/|A|).
        """
        ax, az = self.link_tip(theta)
        big_l, l = self.lever_arm, self.coupler
        rho2 = ax * ax + az * az
        c = (big_l * big_l + rho2 - l * l) / (2.0 * big_l)
        ratio = c / np.sqrt(rho2)
        if np.any(np.abs(ratio) > 1.0):
            raise ValueError("linkage cannot close at this motor angle")
        return np.arctan2(az, ax) + np.arccos(ratio)

    def ratio(self, theta):
        """dα/dθ by implicit differentiation of the closure equation; d/L at θ = 0 (eq. 2)."""
        theta = np.asarray(theta, dtype=float)
        alpha = self.platform_angle(theta)
        ax, az = self.link_tip(theta)
        dax, daz = -self.driving_link * np.sin(theta), self.driving_link * np.cos(theta)
        dc = (ax * dax + az * daz) / self.lever_arm
        g_alpha = -ax * np.sin(alpha) + az * np.cos(alpha)
        g_theta = dax * np.cos(alpha) + daz * np.sin(alpha) - dc
        return -g_theta / g_alpha

    def toggle_angle(self, theta_hi: float = 1.6) -> float:
        """Smallest motor angle θ > 0 where dα/dθ = 0: the linkage folds and the motor loses its
        grip on the tilt (65.8° for Table I's d = 25 mm, l = 31 mm, L = 100 mm)."""
        from scipy.optimize import brentq
        th = np.linspace(0.0, theta_hi, 321)
        r = self.ratio(th)
        i = int(np.argmax(r <= 0))
        if r[i] > 0:
            return float("inf")
        return float(brentq(lambda t: float(self.ratio(t)), th[i - 1], th[i]))

    def coupler_points(self, theta):
        """(A, P): both ends of the coupler for motor angle θ, each (x, z) in m."""
        alpha = self.platform_angle(theta)
        a = self.link_tip(theta)
        return a, (self.lever_arm * np.cos(alpha), self.lever_arm * np.sin(alpha))

    def linear_error(self, theta_max: float, n: int = 2001) -> dict[str, float]:
        """Worst error of α = (d/L)θ (eq. 2) against the exact linkage over |θ| <= theta_max."""
        th = np.linspace(-theta_max, theta_max, n)
        exact = self.platform_angle(th)
        lin = (self.driving_link / self.lever_arm) * th
        err = lin - exact
        i = int(np.argmax(np.abs(err)))
        return {"theta_max_rad": float(theta_max), "max_abs_error_rad": float(abs(err[i])),
                "at_theta_rad": float(th[i]), "max_rel_error": float(abs(err[i]) / np.max(np.abs(exact))),
                "alpha_at_theta_max_rad": float(self.platform_angle(theta_max)),
                "alpha_at_minus_theta_max_rad": float(self.platform_angle(-theta_max))}
