"""What a compiled control law is: the description every law module gives (:class:`Law`), and what
every law shares (the common fields of the record, the feedforward row).

A law is one module: its record fields, its memory (a numpy structured dtype: named fields, not
columns of a shared array), ``reset`` and ``step`` as numba functions, optionally its C emitter
(:class:`CCode`) and the named controllers it brings. ``control.law`` holds the registry (one line per
built-in law; plug-ins by entry point or ``BALLPLATE_LAWS``) and makes the record, the memory and the
dispatch from it. This module imports nothing of ballplate's, so a plug-in can import it first.

The signatures (numba, SI units):

- ``reset(st, x, y, theta_x, theta_y)``: ``st`` the law's own memory (a record of its ``state``
  dtype), for a start at this measurement;
- ``step(st, c, x, y, theta_x, theta_y, x_ref, y_ref, ff) -> (V_x, V_y, θref_x, θref_y)``: ``c`` the
  controller record (``control.law.CONTROLLER_DTYPE``: the :data:`COMMON_FIELDS`, every law's fields,
  the sensors'), ``ff`` a feedforward row (:data:`FF_WIDTH`, zeros when there is none). A law without a
  motor-angle reference returns 0 for θref.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Callable

import numpy as np

#: (name, unit, meaning) of the record's fields every law reads: the period and the limits
COMMON_FIELDS = (
    ("sample_time", "s", "controller period"),
    ("saturate", "-", "1: limit V (and a cascade's θ_ref), with clamping anti-windup"),
    ("max_motor_angle", "rad", "limit of θ_ref"),
    ("max_voltage", "V", "limit of V (the supply)"),
    ("outer_setpoint_weight", "-", "weight w of the reference in the loop: the P term acts on w·x_ref - x "
                                   "(1: the paper's PID; 0: the reference enters through the integral only)"),
)

#: a feedforward row (``sim.feedforward``): on (1 or 0), the reference's velocity x, y (m/s), the motor
#: angle the path needs x, y (rad), and the voltage that drives the motor along it x, y (V)
FF_ON, FF_VX, FF_VY, FF_THX, FF_THY, FF_VOLTX, FF_VOLTY = range(7)
FF_WIDTH = 7


@dataclass(frozen=True)
class CCode:
    """A law's C99 emitter (``export.ccode`` assembles the module from it).

    ``state``: the members of ``ballplate_ctrl_state`` (C declarations, one per line; ``ballplate_real``
    and ``ballplate_est`` are the types); ``code``: the law's functions, among them
    ``static void bp_law_init(ballplate_ctrl_state *st, real_t x, real_t y, real_t theta_x, real_t theta_y)``
    and ``static void bp_law_step(ballplate_ctrl_state *st, const bp_config *P, const ballplate_meas *m,
    const ballplate_refs *r, ballplate_out *o)``; it reads every field of the law as ``P->name``.
    ``est_fields``: the fields kept in ``est_t`` (a mixed build's double); ``derived(rec, precision)``:
    more fields the C reads, {name: (array, comment)}, formed from the record; ``defines(rec)``:
    preprocessor lines the header puts before the state (sizes the state's arrays take from the
    design); ``precisions``: the builds the law's C supports (``export.toolchain.PRECISIONS``).
    """
    state: str
    code: str
    est_fields: tuple[str, ...] = ()
    derived: Callable[[Any, str], dict] | None = None
    defines: Callable[[Any], str] | None = None
    precisions: tuple[str, ...] = ("double", "float", "mixed")


@dataclass(frozen=True)
class Law:
    """One compiled law (see the module docstring)."""
    name: str
    summary: str
    fields: tuple                     # (name, shape, unit, meaning); shape () for a number
    state: np.dtype                   # its memory, named
    reset: Any                        # numba: reset(st, x, y, thx, thy)
    step: Any                         # numba: step(st, c, x, y, thx, thy, xr, yr, ff) -> 4 floats
    motor_angle_reference: bool = False   # whether step's θref are the law's (a cascade's outer loop)
    c: CCode | None = None            # None: `export c` refuses it, saying so
    #: the named controllers the law brings (plug-ins): name -> (summary, design(p, options)), the design
    #: a ``sim.controllers.ControllerDesign`` with ``law`` = this law's name
    controllers: dict = field(default_factory=dict)

    def record_fields(self) -> list:
        """Its fields as numpy dtype entries."""
        return [(n, np.float64, tuple(shape)) if shape else (n, np.float64) for n, shape, _, _ in self.fields]
