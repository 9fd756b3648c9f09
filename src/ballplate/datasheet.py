"""The motors' datasheet (Portescap C23, the paper's appendix) in its own units (oz-in, V/KRPM, g·cm²,
mH), and the conversions to SI that ``params.motor_preset`` applies: the conversion is code that is
tested, not numbers typed twice."""

from __future__ import annotations

import math

# --- unit conversions (datasheet units -> SI) -----------------------------------------------------
OZ_IN_TO_NM = 0.45359237 / 16.0 * 9.80665 * 0.0254  # 1 ounce-force (1/16 lbf, exact) times 1 inch, N·m
RAD_S_PER_KRPM = 1000.0 * 2.0 * math.pi / 60.0  # 1000 rev/min in rad/s


def oz_in_to_nm(torque_oz_in: float) -> float:
    """Torque in ounce-force·inch to N·m."""
    return torque_oz_in * OZ_IN_TO_NM


def v_per_krpm_to_v_s_per_rad(k_v_krpm: float) -> float:
    """Back-EMF constant in V per 1000 rpm to V·s/rad."""
    return k_v_krpm / RAD_S_PER_KRPM


def oz_in_per_amp_to_nm_per_amp(k_oz_in: float) -> float:
    """Torque sensitivity in oz-in/A to N·m/A."""
    return oz_in_to_nm(k_oz_in)


def g_cm2_to_kg_m2(inertia_g_cm2: float) -> float:
    """Moment of inertia in g·cm² to kg·m²."""
    return inertia_g_cm2 * 1e-3 * 1e-4


def oz_in_per_krpm_to_nm_s_per_rad(damping_oz_in_krpm: float) -> float:
    """Viscous damping in oz-in per 1000 rpm to N·m·s/rad."""
    return oz_in_to_nm(damping_oz_in_krpm) / RAD_S_PER_KRPM


# --- the C23 datasheet (appendix), in its own units ----------------------------------------------
# columns: terminal voltage V, torque sensitivity oz-in/A, back EMF V/KRPM, resistance ohm,
# inductance mH, rotor inertia g·cm², friction torque oz-in, damping oz-in/KRPM, rated current A
DATASHEET: dict[str, tuple[float, ...]] = {
    "C23-L33-10": (12, 2.65, 2.00, 0.60, 0.35, 155.4, 3.0, 0.1, 4.75),
    "C23-L33-20": (12, 4.25, 3.15, 1.00, 0.94, 155.4, 3.0, 0.1, 4.3),
    "C23-L33-30": (24, 6.2, 4.6, 1.70, 2.00, 155.4, 3.0, 0.1, 3.0),
    "C23-L33-40": (36, 10.25, 7.6, 4.00, 5.50, 155.4, 3.0, 0.1, 2.0),
    "C23-L33-50": (48, 15.75, 11.5, 9.00, 13.00, 155.4, 3.0, 0.1, 1.4),
    "C23-L40-10": (12, 4.84, 3.58, 0.70, 0.50, 282.5, 3.0, 0.1, 4.9),
    "C23-L40-20": (24, 7.74, 5.72, 0.96, 1.30, 282.5, 3.0, 0.1, 4.3),
    "C23-L40-30": (36, 12.0, 8.82, 2.30, 3.10, 282.5, 3.0, 0.1, 2.75),
    "C23-L40-40": (48, 18.5, 13.82, 5.50, 7.36, 282.5, 3.0, 0.1, 1.8),
    "C23-L40-50": (60, 28.75, 21.22, 12.00, 18.00, 282.5, 3.0, 0.1, 1.1),
}
MOTOR_PRESETS = tuple(DATASHEET)
PAPER_MOTOR = "C23-L40-10"
