"""The physics, once: §IV-B's models (ball, linkage, DC motor), the mechanism's equations of motion
(``derivation`` -> generated ``eom``), friction, and the constants derived from the parameters."""

from .ball import ball_plant_gain, ball_tf
from .linkage import LinkageGeometry, linear_platform_angle
from .motor import identified_motor_tf, motor_first_order, motor_first_order_tf, motor_position_tf, motor_speed_tf

__all__ = ["ball_plant_gain", "ball_tf", "LinkageGeometry", "linear_platform_angle",
           "identified_motor_tf", "motor_first_order", "motor_first_order_tf", "motor_position_tf",
           "motor_speed_tf"]
