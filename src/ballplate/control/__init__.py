"""The cascade PID of Fig. 19/22 (§IV-E, §IV-F): options, gains, the controller object
(``control.cascade``) and its compiled step (``control.pid``)."""

from .cascade import (DERIVATIVES, CascadeController, CascadeGains, ControllerOptions, RecordController,
                      controller_record, controller_records)

__all__ = ["DERIVATIVES", "CascadeController", "CascadeGains", "ControllerOptions", "RecordController", "controller_record",
           "controller_records"]
