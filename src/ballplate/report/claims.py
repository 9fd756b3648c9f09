"""The paper-against-measured rows of ``results.json`` and of the report's table: every printed
number and claim of §IV-§V beside what the steps measured (``build_rows``).
"""

from __future__ import annotations

import math

from .. import paper
from ..sim.scenario import PUSHED
from .context import Context, Row, claim_row, input_row, num_row

#: Fig. 27's "almost non-existent difference", in numbers: the identified tf's largest errors over the
#: 12 V step as a share of the final speed and of the final angle
SPEED_ERROR_SHARE = 0.05


ANGLE_ERROR_SHARE = 0.01


# --- the comparison rows --------------------------------------------------------------------------
def _guard(rows, what, fn):
    try:
        rows.extend(fn())
    except Exception as exc:  # a row group whose step failed: say so, keep going
        rows.append(Row(what, None, None, "", "error", f"{type(exc).__name__}: {exc}"))


def _design_rows(ctx):
    """The §IV-E design against eqs. (25)-(35), the plant gain, test 5's verge of instability."""
    d = ctx.design
    out = []
    for loop, ref, eqs in (("inner", paper.INNER, ("25", "27", "28", "30")),
                           ("outer", paper.OUTER, ("31", "32", "33", "35"))):
        x = d[loop]
        out += [num_row(f"{loop} loop ζ (eq. {eqs[0]})", ref["zeta"], x["zeta"], "-", 2e-3),
                num_row(f"{loop} loop ω_n (eq. {eqs[0]})", ref["wn"], x["wn"], "rad/s", 2e-3),
                num_row(f"{loop} loop quadratic (eq. {eqs[1]})", ref["quadratic"], x["quadratic"], "-", 2e-3),
                num_row(f"{loop} loop desired polynomial (eq. {eqs[2]})", ref["poly"], x["poly"], "-", 2e-3,
                        "the paper rounds ζω_n before multiplying out" if loop == "outer" else "")]
        for k in ("kp", "ki", "kd"):
            out.append(num_row(f"{loop} loop {k.upper()} (eq. {eqs[3]})", ref[k], x[k], "-", 2e-3))
    out.append(num_row("outer loop non-dominant pole (s + 11.43)", paper.OUTER["extra_pole"],
                       -d["outer"]["extra_pole"], "rad/s", 2e-3))
    out.append(num_row("ball plant gain 5gd/(7L), eq. (34)-(35)", paper.BALL_PLANT_GAIN_EQ34,
                       d["plant_gain"], "m/s²/rad", 1e-4, "standard gravity 9.80665 m/s²"))
    out.append(num_row("ball plant gain, eq. (21)-(22)", paper.BALL_PLANT_GAIN_EQ21, d["plant_gain"],
                       "m/s²/rad", 2e-4,
                       "eq. (21) prints 1.7519, eq. (34) 1.75119: the same quantity, 0.04 % apart; we "
                       "compute 1.75119 (g = 9.81 would give 1.7518)"))
    t5 = d["tuned"]["test5"]
    out.append(claim_row("test 5 gains (16.49, 17.6, 0.6) at the verge of instability (§V)", "at the verge",
                         {"max_re_ideal_inner": t5["ideal_inner"]["max_real_part"],
                          "max_re_actual_inner": t5["actual_inner"]["max_real_part"],
                          "critical_ki": t5["critical_ki_ideal_inner"]}, "1/s",
                         0 < t5["ideal_inner"]["max_real_part"] < 0.05,
                         f"Routh: K_I beyond {t5['critical_ki_ideal_inner']:.2f} is unstable with the ideal "
                         f"inner loop; 17.6 is {100 * (17.6 / t5['critical_ki_ideal_inner'] - 1):.1f} % past it",
                         criterion="the loop's rightmost pole (ideal inner loop) has 0 < Re < 0.05 1/s"))
    return out


def _motor_rows(ctx):
    """The motor's inputs (Table II), its identification (eq. 23, Fig. 25) and validation (Fig. 27, 28)."""
    v = ctx.motor_validation
    m = ctx.models["motor"]
    e = v["extras"]
    note = (f"the paper's DC gain 1796/61.41 = {e['paper_dc_gain']:.3f} rad/s/V equals 1/K_b = "
            f"{e['one_over_kb']:.3f}: its Simscape motor had no viscous damping; ours keeps the datasheet's, "
            f"and the armature's {e['tau_e_ms']:.2f} ms lag makes the true response second order (poles "
            f"{e['poles'][0]:.1f} and {e['poles'][1]:.0f} 1/s), which a one-pole fit absorbs by a slower pole")
    return [
        input_row("back-EMF constant (Table II)", paper.TABLE_II["back_emf_constant"], m["back_emf_constant"],
                  "V/(rad/s)", "from the datasheet's 3.58 V/KRPM"),
        input_row("rotor inertia (Table II)", paper.TABLE_II["rotor_inertia"], m["rotor_inertia"], "kg·m²"),
        input_row("armature resistance (Table II)", paper.TABLE_II["resistance"], m["resistance"], "Ω"),
        input_row("armature inductance (Table II)", paper.TABLE_II["inductance"], m["inductance"], "H"),
        num_row("identified motor gain (eq. 23)", paper.IDENTIFIED_MOTOR_GAIN, v["gain"], "rad/s²/V", 0.01, note),
        num_row("identified motor pole (eq. 23)", paper.IDENTIFIED_MOTOR_POLE, v["pole"], "1/s", 0.01, note),
        num_row("identification best fit (Fig. 25)", paper.IDENTIFICATION_FIT_PCT, v["fit_percent"], "%", 0.5,
                "NRMSE fit of a one-pole model to the 12 V step of eq. (8)-(11) over 0.4 s; "
                "the unmodelled armature lag costs the few percent", abs_tol=True),
        claim_row("the motor tf reproduces the motor's speed and angle (Fig. 27)", "almost non-existent difference",
                  {"max_speed_error_rad_s": v["max_speed_error_rad_s"], "max_angle_error_deg":
                   math.degrees(v["max_angle_error_rad"])}, "",
                  v["max_speed_error_rad_s"] < SPEED_ERROR_SHARE * v["final_speed_rad_s"]
                  and v["max_angle_error_rad"] < ANGLE_ERROR_SHARE * v["final_angle_rad"],
                  "largest in the first milliseconds (the armature lag); the errors over time are panel c "
                  "of Fig. 27",
                  criterion=f"speed error < {100 * SPEED_ERROR_SHARE:g} % of the final speed "
                            f"({SPEED_ERROR_SHARE * v['final_speed_rad_s']:.1f} rad/s) and angle error < "
                            f"{100 * ANGLE_ERROR_SHARE:g} % of the final angle "
                            f"({math.degrees(ANGLE_ERROR_SHARE * v['final_angle_rad']):.1f}°), over the whole 0.4 s"),
        claim_row("inner loop meets its spec Mp 5 %, ts 0.2 s (Fig. 28)", "performs according to what was planned",
                  {"overshoot_pct": v["inner_loop_on_identified_motor"]["overshoot_pct"],
                   "settling_time_s": v["inner_loop_on_identified_motor"]["settling_time_s"],
                   "overshoot_on_loaded_motor_pct": v["inner_loop_on_loaded_motor"]["overshoot_pct"]}, "",
                  v["inner_loop_on_identified_motor"]["overshoot_pct"] <= 5.5
                  and (v["inner_loop_on_identified_motor"]["settling_time_s"] or 9) <= 0.2,
                  "the poles are where eq. (28) puts them, but the PID's zeros are not in the "
                  "spec's second-order model: the step overshoots; on the motor loaded by the "
                  "platform the overshoot grows further",
                  criterion="on the identified motor: overshoot <= 5.5 % (the spec's 5 % and a tenth) and "
                            "settling (2 % band) <= 0.2 s"),
    ]


def _plant_rows(ctx):
    """The plant's validation (Fig. 24, §VI)."""
    v = ctx.plant_validation
    return [num_row("plant validation max error, multibody vs eq. (21) (Fig. 24b)", paper.VALIDATION_MAX_ERROR_M * 1e3,
                    v["max_error_mm"], "mm", 0.5,
                    "our joints are near-rigid and the ball rolls without slipping; with MuJoCo's default "
                    "(soft) equality constraints the linkage gives way under the ball and the error is "
                    f"{v['soft_joints_max_error_mm']:.2f} mm - a compliant joint or contact in the paper's "
                    "Simscape model would explain its 2.5 mm",
                    abs_tol=True)]


def _test_rows(ctx, plant):
    """Tests 1-6 on ``plant``: settling, references reached, the tuned tests' behaviour (§V-VI)."""
    from ..sim.verdict import SETTLE_MARGIN
    t = ctx.tests[plant]
    out = []
    for name in PUSHED:
        m = t[name]
        ts_ = [a["settling_time_s"] for a in m["axes"].values()]
        worst = None if None in ts_ else max(ts_)
        out.append(claim_row(f"{name} ({plant}): settles in less than 5 s (§VI)", "< 5 s", worst, "s",
                             worst is not None and worst < paper.SETTLING_CLAIM_S,
                             "2 % band (at least 1 mm) around the reference, before the first push",
                             criterion=f"both axes settled (in the band {SETTLE_MARGIN:g} s before the "
                                       f"first push at the latest) in < {paper.SETTLING_CLAIM_S:g} s"))
        sse = max(abs(a["steady_state_error_mm"]) for a in m["axes"].values())
        out.append(claim_row(f"{name} ({plant}): reaches its reference (§VI)", "stationary error reached",
                             sse, "mm", sse < 1.0,
                             criterion="|ball - reference| < 1 mm on both axes just before the first push"))
        peaks = [round(d["peak_deviation_mm"], 1) for d in m["disturbances"]]
        hl = m.get("hop_list", [])
        hop_note = "" if not hl else (
            "; the plate dropped away faster than the ball falls and the ball hopped "
            + ", ".join(f"at {h['t_s']:.2f} s ({h['height_mm']:.1f} mm)" for h in hl)
            + ": the paper's assumption that the ball always touches the platform does not hold there, "
            "and this plant flies it and lands it (models.contact)")
        out.append(claim_row(f"{name} ({plant}): rejects the pushes, ball stays on (§VI)",
                             "reacts promptly to disturbances", peaks, "mm",
                             m["ball_on_plate"] and m["stable"], "peak deviation per push" + hop_note,
                             criterion="the ball stays on the plate, the linkage never folds and the run's "
                                       "verdict after the last push is settled"))
    m1, m4, m5, m6 = t["test1"], t["test4"], t["test5"], t["test6"]
    st1 = max(a["settling_time_s"] or math.inf for a in m1["axes"].values())
    pi_zero = ctx.design["pi_zero"] if ctx.design is not None else float("nan")
    out.append(claim_row(f"test1 ({plant}): settling near the designed 3.5 s (§VI-VII)", "3.5 s achieved",
                         st1 if math.isfinite(st1) else "not settled", "s", st1 <= paper.DESIGN_SETTLING_OUTER_S * 1.1,
                         f"the design's poles assume no zeros; the PI zero at -K_I/K_P = {pi_zero:.2f} 1/s "
                         "sits by the dominant poles and slows the tail",
                         criterion=f"settling time <= {paper.DESIGN_SETTLING_OUTER_S * 1.1:.2f} s "
                                   f"(the designed {paper.DESIGN_SETTLING_OUTER_S:g} s and a tenth)"))
    os1 = m1["axes"]["x"]["overshoot_pct"]
    out.append(num_row(f"test1 ({plant}): overshoot against the 5 % spec", 5.0, os1, "%", 1.0,
                       "same reason: the PID's zeros (derivative on the measurement leaves K_P s + K_I)",
                       abs_tol=True))
    os4 = max(a["overshoot_pct"] or 0.0 for a in m4["axes"].values())
    nofric = ctx.whatif.get("test4_no_friction_overshoot_pct", float("nan"))
    out.append(claim_row(f"test4 ({plant}): no overshoot at all (Fig. 32)", "0 %", os4, "%", os4 < 0.1,
                         f"{os4 * abs(m4['axes']['x']['reference_mm']) / 100:.2f} mm, "
                         f"{'inside' if os4 * abs(m4['axes']['x']['reference_mm']) / 100 <= 1.0 else 'outside'} "
                         "the 1 mm band: the motors' dry friction (datasheet) makes the loop hunt (stick-slip); "
                         f"{nofric:.2f} % on the nonlinear plant without friction",
                         criterion="overshoot < 0.1 % on both axes"))
    st4 = max(a["settling_time_s"] or math.inf for a in m4["axes"].values())
    rip4 = max(a["ball_ripple_mm"] or 0.0 for a in m4["axes"].values())
    mrip4 = max(a["motor_ripple_deg"] or 0.0 for a in m4["axes"].values())
    out.append(claim_row(f"test4 ({plant}): much faster than the design gains", "faster",
                         st4 if math.isfinite(st4) else "not settled", "s", st4 < st1,
                         "" if st4 < st1 else
                         f"the motors' dry friction (datasheet) makes this loop hunt: {rip4:.2f} mm of ball "
                         f"and {mrip4:.1f}° of motor ripple (peak to peak) before the first push, so the ball "
                         "leaves the 1 mm band again and again",
                         criterion="test 4 settles sooner than test 1 (settling time, worse axis)"))
    out.append(claim_row(f"test5 ({plant}): at the verge of destabilising (Fig. 33)", "verge", m5["stability"], "",
                         not m5["stable"], "reference 20 mm: a 50 mm step throws the ball off",
                         criterion="the run's verdict is anything but settled (oscillating, diverging, lost)"))
    r6, r4 = m6["axes"]["x"]["rise_time_s"], m4["axes"]["x"]["rise_time_s"]
    out.append(claim_row(f"test6 ({plant}): fast underdamped, overshoots (Fig. 34)", "fast, with overshoot",
                         {"rise_time_s": r6, "overshoot_pct": m6["axes"]["x"]["overshoot_pct"]}, "",
                         r6 is not None and r4 is not None and r6 < r4
                         and (m6["axes"]["x"]["overshoot_pct"] or 0.0) > 5,
                         criterion="rise time shorter than test 4's and overshoot > 5 %"))
    st6 = max(a["settling_time_s"] or math.inf for a in m6["axes"].values())
    re6, im6 = max(ctx.design["tuned"]["test6"]["ideal_inner"]["poles"]) if ctx.design is not None else (math.nan, 0)
    zeta6 = -re6 / math.hypot(re6, im6)
    rip6 = max(a["ball_ripple_mm"] or 0.0 for a in m6["axes"].values())
    mrip6 = max(a["motor_ripple_deg"] or 0.0 for a in m6["axes"].values())
    why6 = (f"the ideal loop's poles {re6:.2f} ± {abs(im6):.2f}j predict 4/|Re| = {4 / -re6:.1f} s"
            + ("" if math.isfinite(st6) else
               f"; here the motors' dry friction makes the loop hunt ({rip6:.2f} mm of ball and "
               f"{mrip6:.1f}° of motor ripple, peak to peak, before the first push) and the ball never "
               "stays inside the 1 mm band"))
    out.append(claim_row(f"test6 ({plant}): settling time of around 3 s (§VI)", "about 3 s",
                         st6 if math.isfinite(st6) else "never settles", "s", 2.0 <= st6 <= 4.0, why6,
                         criterion="settling time between 2 and 4 s"))
    os6 = m6["axes"]["x"]["overshoot_pct"]
    out.append(claim_row(f"test6 ({plant}): overshoot slightly smaller than the original (§VI)",
                         "smaller than test 1", {"test6_pct": os6, "test1_pct": os1}, "%", os6 < os1,
                         f"K_D = 2.4 leaves the loop with ζ = {zeta6:.2f} "
                         f"({100 * math.exp(-zeta6 * math.pi / math.sqrt(1 - zeta6**2)):.0f} % for a pure "
                         "second-order loop); the design gains overshoot through their PI zero instead",
                         criterion="test 6's overshoot < test 1's"))
    return out


def _limit_rows(ctx):
    """The paper's limits and Table I, read back from the models."""
    lm = ctx.limits
    t1 = lm["table_i_in_models"]
    names = {"lever_arm": ("platform arm L (Table I)", "m"), "driving_link": ("driving link d (Table I)", "m"),
             "ball_radius": ("ball radius r (Table I)", "m"), "coupler": ("coupler l (Table I)", "m"),
             "platform_mass": ("platform mass (Table I)", "kg"),
             "driving_link_mass": ("driving link mass (Table I)", "kg"),
             "ball_mass": ("ball mass (Table I)", "kg"), "coupler_mass": ("coupler mass (Table I)", "kg")}
    # inputs, as Table II's rows are: read back from the compiled MuJoCo model to show the model holds
    # the printed values (a result of ours they are not, so they are never counted as matches)
    out = [input_row(label, paper.TABLE_I[k], t1[k], unit, "an input, read back from the compiled MuJoCo model")
           for k, (label, unit) in names.items()]
    out.append(input_row("plate 200 x 200 mm (§IV-A)", paper.PLATE_SIDE, t1["plate_side"], "m",
                         "an input, read back from the compiled MuJoCo model"))
    r = lm["test3_largest_reference_m"]
    out.append(claim_row("test3: 75 mm is the limiting reference for the design gains (§V)",
                         paper.REFERENCE_LIMIT_TEST3 * 1e3, r * 1e3, "mm",
                         abs(r - paper.REFERENCE_LIMIT_TEST3) <= 0.1 * paper.REFERENCE_LIMIT_TEST3,
                         f"the largest diagonal reference (x = -y) whose ball survives test 3's pushes and "
                         f"settles, by bisection on the multibody plant: between {lm['test3_bracket_m'][0] * 1e3:.1f} "
                         f"and {lm['test3_bracket_m'][1] * 1e3:.1f} mm (the usable edge is {lm['edge_m'] * 1e3:.0f} mm)",
                         criterion=f"the largest reference within 10 % of {paper.REFERENCE_LIMIT_TEST3 * 1e3:g} mm"))
    out.append(claim_row("test4 gains: the ball can sit at the very edge of the platform (§VI)", "at the edge",
                         {"test4_gains_on_plate": lm["test4_gains_at_edge_on_plate"],
                          "design_gains_on_plate": lm["design_gains_at_edge_on_plate"]}, "",
                         lm["test4_gains_at_edge_on_plate"],
                         f"reference at the usable edge ({lm['edge_m'] * 1e3:.0f} mm, both axes), multibody plant",
                         criterion="with test 4's gains the ball stays on the plate for the whole run"))
    return out


def build_rows(ctx: Context) -> list[Row]:
    """The comparison table: each section's rows (a section that fails is one row saying so)."""
    rows: list[Row] = []

    _guard(rows, "control design", lambda: _design_rows(ctx))
    _guard(rows, "motor validation", lambda: _motor_rows(ctx))
    _guard(rows, "plant validation", lambda: _plant_rows(ctx))
    _guard(rows, "tests on the multibody plant", lambda: _test_rows(ctx, "multibody"))
    _guard(rows, "tests on the nonlinear plant", lambda: _test_rows(ctx, "nonlinear"))
    _guard(rows, "the paper's limits and Table I", lambda: _limit_rows(ctx))
    return rows
