"""The controllers, compiled: the registry of laws (``control.law``), what a law is
(``control.lawspec``), the cascade PID of Fig. 19/22 (§IV-E, §IV-F: its options, gains and objects in
``control.cascade``, its compiled step in ``control.pid``), the LQR (``control.lqr``) and the sensors
and driver between them and the plant (``control.hardware``).

The names below load on first use: a plug-in law imports ``ballplate.control.lawspec`` alone, which
must not build the registry (``control.law``) before the plug-in itself is defined.
"""

from importlib import import_module

__all__ = ["DERIVATIVES", "CascadeController", "CascadeGains", "ControllerOptions", "LawStepper", "controller_record",
           "controller_records"]


def __getattr__(name: str):
    if name in __all__:
        return getattr(import_module(".cascade", __name__), name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
