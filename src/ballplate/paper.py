"""The numbers the paper prints, as oracles for comparison (never used to compute a result)."""

BALL_PLANT_GAIN_EQ21 = 1.7519        # eq. (21)-(22)
BALL_PLANT_GAIN_EQ34 = 1.75119       # eq. (34)-(35)
IDENTIFIED_MOTOR_GAIN = 1796.0       # eq. (23)
IDENTIFIED_MOTOR_POLE = 61.41        # eq. (23)
IDENTIFICATION_FIT_PCT = 99.13       # Fig. 25
VALIDATION_MAX_ERROR_M = 2.5e-3      # §VI, Fig. 24b
SETTLING_CLAIM_S = 5.0               # §VI: "in less than 5 seconds"
DESIGN_SETTLING_OUTER_S = 3.5

INNER = {"zeta": 0.6901, "wn": 28.98, "quadratic": [1.0, 40.0, 839.84],
         "poly": [1.0, 240.0, 8839.84, 167968.0], "kp": 4.922, "ki": 93.523, "kd": 0.0994}
OUTER = {"zeta": 0.6901, "wn": 1.6561, "quadratic": [1.0, 2.2858, 2.743],
         "poly": [1.0, 13.7158, 28.8697, 31.3525], "kp": 16.486, "ki": 17.903, "kd": 7.83,
         "extra_pole": 11.43}

TUNED_GAINS = {"test4": (16.49, 0.0, 6.5), "test5": (16.49, 17.6, 0.6), "test6": (16.49, 0.0, 2.4)}

# Table I (the mechanism, SI) and Table II (the motor, SI)
TABLE_I = {"lever_arm": 0.100, "driving_link": 0.025, "ball_radius": 0.010, "coupler": 0.031,
           "platform_mass": 0.50193, "driving_link_mass": 0.001136, "ball_mass": 0.032882, "coupler_mass": 0.000733}
TABLE_II = {"resistance": 0.7, "inductance": 0.5e-3, "back_emf_constant": 0.0342, "rotor_inertia": 282.5e-7}
PLATE_SIDE = 0.200                   # §IV-A: 200 x 200 mm
REFERENCE_LIMIT_TEST3 = 0.075        # §V: test 3, "the limiting conditions" with the design gains
