"""The report's words and sections: the discussion, the agreement, the HMI, the controllers, the
learned controller; each from the numbers the steps measured.
"""

from __future__ import annotations

import base64
import html
import math
from pathlib import Path

from .. import paper
from ..sim.scenario import PUSHED
from .context import TESTS, Context

# --- the report -----------------------------------------------------------------------------------
CAPTIONS = {"fig24_plant_validation.png": "Fig. 24 - the x motor held at 1°: the multibody ball against eq. (21)",
            "fig25_motor_identification.png": "Fig. 25 - 12 V step of the full motor model and the identified first-order fit",
            "fig27_motor_validation.png": "Fig. 27 - the identified motor tf against the full motor model (speed, angle, and both errors over the run)",
            "fig28_inner_loop_step.png": "Fig. 28 - the inner loop's step response, design motor and loaded motor",
            "motor_loaded.png": "the motor driving the platform: identification of the loaded motor",
            "plants_agreement.png": "the nonlinear plant against the multibody plant, tests 1-6",
            "controllers_test1_multibody.png": "test 1 on the multibody plant with each named controller: the "
                                               "ball's x, the x motor's angle and voltage, the pushes marked",
            "controllers_test3_limits_multibody.png": "test 3 on the multibody plant: each controller's motor angle "
                                                      "and plate tilt against the linkage's fold and the MPC's limit, "
                                                      "and the ball's height above the plate (its hops)"}


def caption(path: Path, captions: dict | None = None) -> str:
    """A figure's caption: this run's (``captions``, by file name), else the standing one, else its name."""
    path = Path(path)
    return (captions or {}).get(path.name) or CAPTIONS.get(path.name) or path.stem.replace("_", " ")


def img(path: Path, captions: dict | None = None) -> str:
    data = base64.b64encode(Path(path).read_bytes()).decode()
    cap = caption(path, captions)
    return (f'<figure><img src="data:image/png;base64,{data}" alt="{html.escape(cap)}">'
            f'<figcaption>{html.escape(cap)}</figcaption></figure>')


def discussion(ctx: Context) -> list[str]:
    """Plain-words discussion; every number in it comes from this run."""
    out = []
    d, mv, pv = ctx.design, ctx.motor_validation, ctx.plant_validation
    if d:
        worst = max(abs(d[lp][k] / getattr(paper, lp.upper())[k] - 1) for lp in ("inner", "outer")
                    for k in ("kp", "ki", "kd"))
        out.append(
            "<b>Design.</b> The pole-placement design of §IV-E is reproduced: ζ, ω<sub>n</sub>, both polynomials and all "
            f"six gains agree with the paper within {100 * worst:.2g} % (outer K<sub>P</sub> {d['outer']['kp']:.3f} "
            f"against {paper.OUTER['kp']}). "
            "The small differences are the paper's rounding of ζω<sub>n</sub> and of 5gd/(7L) before multiplying out. "
            "Standard gravity gives 5gd/(7L) = 1.75119, the value of eq. (34); eq. (21)'s 1.7519 is 0.04 % off it.")
    if pv:
        out.append(
            f"<b>Plant validation.</b> With the x motor held at 1° the multibody ball follows eq. (21) to within "
            f"{pv['max_error_mm']:.3f} mm over 2.5 s (paper: about 2.5 mm). We made MuJoCo's equality constraints "
            "near-rigid, like Simscape's ideal joints; with MuJoCo's default impedance the linkage gives way under "
            f"the ball's weight, and that alone brings the error to {pv['soft_joints_max_error_mm']:.2f} mm. A compliant "
            "element in the paper's model (its penalty contact, say) would account for its larger error; we cannot "
            "check which.")
    if mv:
        out.append(
            f"<b>Motor identification.</b> From a 12 V step of the full motor model we identify "
            f"{mv['gain']:.0f}/(s + {mv['pole']:.2f}) with a {mv['fit_percent']:.2f} % fit (paper: 1796/(s + 61.41), "
            f"99.13 %). The paper's DC gain, 1796/61.41 = {mv['extras']['paper_dc_gain']:.3f} rad/s/V, equals "
            f"1/K<sub>b</sub> = {mv['extras']['one_over_kb']:.3f}: its simulated motor had "
            f"no viscous damping. Ours keeps the datasheet's damping (DC gain {mv['dc_gain_rad_s_per_v']:.2f}). The "
            f"armature's {mv['extras']['tau_e_ms']:.2f} ms time constant makes the real response second order (poles "
            f"{mv['extras']['poles'][0]:.1f} and {mv['extras']['poles'][1]:.0f} 1/s); a one-pole fit trades the initial "
            "lag against the slope, which explains both the slower pole and the lower fit. Our estimator (ARX start, "
            "output-error refinement) recovers a true first-order system exactly (a test checks it).")
        out.append(
            f"<b>The loaded motor.</b> Driving the platform, the motor sees the plate's inertia through the linkage, "
            f"(d/L)² times it, {mv['extras']['inertia_ratio']:.1f} times the rotor's and links'. Identified under load "
            f"(with the datasheet's friction) it is {mv['loaded']['gain']:.0f}/(s + "
            f"{mv['loaded']['pole']:.1f}), and the inner loop designed on the unloaded motor overshoots "
            f"{mv['inner_loop_on_loaded_motor']['overshoot_pct']:.0f} % instead of "
            f"{mv['inner_loop_on_identified_motor']['overshoot_pct']:.0f} %, settling in "
            f"{mv['inner_loop_on_loaded_motor']['settling_time_s']:.2f} s instead of "
            f"{mv['inner_loop_on_identified_motor']['settling_time_s']:.2f} s. Even on the design motor the step "
            "overshoots more than the 5 % spec: the poles are placed, but the PID's zeros are not part of the "
            "second-order spec.")
    if d and "coupled" in d:
        c = d["coupled"]
        out.append(
            "<b>Why the sensor frame matters.</b> A rolling ball on a plate that pivots below it is pushed by the "
            "plate's angular acceleration (a term c·α̈ that the paper's equation drops). Measured in the platform's "
            f"own axes, the ball's response to the tilt has zeros at ±{d['tilt_zeros']:.1f} rad/s, and the ideal outer "
            "derivative, whose gain rises without bound, makes the paper's cascade unstable: the linearised loop's "
            f"largest real part is {c['platform']['design']:+.2f} 1/s with the design gains. Measured in world axes, "
            "which is what a Simscape Transform Sensor reports unless told otherwise, most of that term cancels: "
            f"{c['world']['design']:+.3f} 1/s (the design places {max(z[0] for z in d['outer']['poles']):+.3f}), and test 5's gains sit at {c['world']['test5']:+.3f} "
            "1/s, the verge the paper describes. The multibody plant behaves so: with the platform-axes sensor "
            + (f"the ball of test 1 leaves the plate at {ctx.whatif['platform_sensor_fell_at_s']:.2f} s. "
               if ctx.whatif.get("platform_sensor_fell_at_s") is not None
               else "test 1 (run without pushes) keeps the ball on the plate, against the analysis. ")
            + "We therefore measure in world axes, as the paper most "
            "likely did; `[sensor] frame = \"platform\"` gives the other reading, and a derivative filter on the outer "
            "loop (`--outer-filter-n`) is then needed. Our nonlinear plant keeps the c·α̈ term, so it and the "
            "multibody plant agree.")
    if ctx.tests:
        t = ctx.tests
        mb = t.get("multibody", {})
        if mb:
            st = [max(a["settling_time_s"] or math.inf for a in mb[n]["axes"].values()) for n in PUSHED]
            os1 = mb["test1"]["axes"]["x"]["overshoot_pct"]
            pz = d["pi_zero"] if d else float("nan")
            out.append(
                f"<b>Tests 1-3.</b> On the multibody plant the ball reaches all three references and settles in "
                f"{min(st):.1f}-{max(st):.1f} s (paper: less than 5 s), and takes "
                f"{', '.join(str(len(mb[n]['disturbances'])) for n in ('test1', 'test2', 'test3'))} pushes. Test 1 does not "
                f"settle in the designed 3.5 s, and it overshoots {os1:.0f} %, not 5 %: the design places the poles of "
                "an ideal inner loop and ignores the zeros that the PID puts into the closed loop (the PI zero at "
                f"-K<sub>I</sub>/K<sub>P</sub> = {pz:.2f} 1/s lies right beside the dominant poles).")
            os4 = max(a["overshoot_pct"] or 0.0 for a in mb["test4"]["axes"].values())
            wi = ctx.whatif
            st6 = max(a["settling_time_s"] or math.inf for a in mb["test6"]["axes"].values())
            rises = {n: mb[n]["axes"]["x"]["rise_time_s"] or math.inf for n in ("test1", "test4", "test6")}
            r6_fastest = rises["test6"] < min(rises["test1"], rises["test4"])
            t4_real = bool(d and all(abs(z[1]) < 1e-9 for z in d["tuned"]["test4"]["ideal_inner"]["poles"]))
            out.append(
                "<b>Tests 4-6.</b> Test 4 (K<sub>I</sub> = 0) is "
                + ("overdamped" if t4_real else "underdamped") + " in the design's model (its ideal-inner-loop "
                + ("poles are all real" if t4_real else "poles are complex") + ") and without friction overshoots "
                + f"{wi.get('test4_no_friction_overshoot_pct', float('nan')):.2f} % on the nonlinear plant. "
                "With the datasheet's dry friction (stiction and Coulomb, 3 oz-in) the motor sticks until the inner "
                "loop's integrator winds up past the friction torque, then slips: a stick-slip limit cycle of "
                f"{max(a['motor_ripple_deg'] or 0 for a in mb['test4']['axes'].values()):.1f}° of motor angle and "
                f"{max(a['ball_ripple_mm'] or 0 for a in mb['test4']['axes'].values()):.2f} mm of ball (peak to peak, "
                f"multibody), which leaves {os4:.1f} % overshoot and keeps the ball from staying in the 1 mm band. "
                "The paper's simulated motor had none. Test 5 oscillates without settling; "
                + (f"with a 50 mm step the ball leaves the plate at {wi['test5_50mm_fell_at_s']:.2f} s, so it runs at "
                   "20 mm. " if wi.get("test5_50mm_fell_at_s") is not None else "it runs at 20 mm. ")
                + f"Test 6 {'rises fastest' if r6_fastest else 'does not rise fastest'} and "
                + ("overshoots, as in the paper, " if mb["test6"]["axes"]["x"]["overshoot_pct"] > 5 else
                   "hardly overshoots, unlike the paper, ")
                + (f"but it settles in {st6:.1f} s rather than 'around 3 s'" if math.isfinite(st6) else
                   "but the same friction limit cycle keeps it from settling at all (paper: 'around 3 s')")
                + ", and overshoots "
                f"{mb['test6']['axes']['x']['overshoot_pct']:.0f} % against the design gains' {os1:.0f} %.")
        out.append(
            "<b>Choices the paper leaves open.</b> The derivative acts on the measurement (the default; `--derivative "
            "error` is kept): on the linear plant test 4 overshoots "
            f"{ctx.whatif.get('test4_linear_overshoot_pct', {}).get('measurement', float('nan')):.2f} % that way, and "
            f"{ctx.whatif.get('test4_linear_overshoot_pct', {}).get('error', float('nan')):.1f} % with the "
            "derivative on the error, whose zero at -K<sub>P</sub>/K<sub>D</sub> = "
            f"{(d or {}).get('test4_error_zero', float('nan')):.2f} 1/s overshoots even an overdamped loop. "
            "The paper says test 4 has no overshoot at all, so the measurement it is. The outer loop's output is "
            f"limited to ±{math.degrees(ctx.params.linkage.max_motor_angle):.0f}° of motor angle: the linkage of "
            f"Table I folds at {ctx.models['toggle_deg']:.1f}°" if ctx.models else "")
        if ctx.models:
            wi = ctx.whatif
            fell = wi.get("test3_at_40deg_left_plate")
            out[-1] += (", and the loaded inner loop overshoots its reference, so a wider limit lets the motor run "
                        "past the fold, where tilting it further tilts the plate back"
                        + (f" (test 3 with ±40° loses the ball at {wi['test3_at_40deg_fell_at_s']:.1f} s)" if fell else "")
                        + ". Pushes: " + _push_summary() + ". The paper gives none of these numbers.")
    return out


def agreement_section(ctx: Context) -> str:
    """The two plants against each other, and the friction model's sensitivity to its step."""
    ag, fs = ctx.agreement, ctx.friction_sensitivity
    if not ag:
        return ""

    def f(v, fmt="{:.3f}"):
        return "-" if v is None else fmt.format(v)

    def pair(d):
        return " / ".join(f(v, "{:.2f}") for v in d)

    def settles(d):   # run_metrics gives no settling time to a step not seen to stay in its band
        return " / ".join("not settled" if v is None else f"{v:.2f}" for v in d)

    def kept(d):
        return " / ".join("kept" if d[k] else "lost" for k in ("nonlinear", "multibody"))

    def hopped(r):
        return " / ".join(f"{r['hops'][k]} ({r['max_hop_height_mm'][k]:.1f})" for k in ("nonlinear", "multibody"))

    rows = []
    for case, tests in ag.items():
        for name, r in tests.items():
            rows.append(f"<tr><td>{case.replace('_', ' ')}</td><td>{name}</td><td>{f(r['max_deviation_mm'])}</td>"
                        f"<td>{kept(r['ball_on_plate'])}</td><td>{hopped(r)}</td>"
                        f"<td>{settles(r['settling_time_s']['nonlinear'])} vs "
                        f"{settles(r['settling_time_s']['multibody'])}</td><td>{pair(r['motor_ripple_deg']['nonlinear'])} vs "
                        f"{pair(r['motor_ripple_deg']['multibody'])}</td></tr>")
    table = ("<table><tr><th>motor friction</th><th>run</th><th>max |Δ| whole run [mm]</th>"
             "<th>ball nonlinear / multibody</th><th>hops (highest [mm]) nonlinear / multibody</th>"
             "<th>settling x / y [s] nonlinear vs multibody</th><th>motor ripple x / y [°] nonlinear vs multibody</th>"
             "</tr>" + "".join(rows) + "</table>")
    sens = ""
    if fs:
        srows = "".join(f"<tr><td>{n}</td><td>{settles(a for a, _ in r['settling_time_s'])}</td>"
                        f"<td>{settles(b for _, b in r['settling_time_s'])}</td><td>{f(r['max_relative_change'] and 100 * r['max_relative_change'], '{:.2f}')}</td>"
                        f"<td>{pair(a for a, _ in r['motor_ripple_deg'])}</td><td>{pair(b for _, b in r['motor_ripple_deg'])}</td></tr>"
                        for n, r in fs.items())
        finer = next(iter(fs.values()))["finer"]
        sens = (f"<h3>The friction model's step</h3><p>Dry friction is solved per integration step (no smoothing "
                f"constant); its only numerical parameter is the step. With a {finer}x finer step:</p>"
                "<table><tr><th>test</th><th>settling x / y [s]</th><th>finer step</th><th>largest change [%]</th>"
                "<th>motor ripple [°]</th><th>finer step</th></tr>" + srows + "</table>")
    figs = "".join(img(p) for p in ctx.figures.get("agreement", []))
    return ("<h2>The nonlinear plant against the multibody plant</h2><p>The nonlinear plant is the derivation of "
            "<code>models/derivation.py</code> (Kane's method); the multibody plant is MuJoCo, built from the same "
            "parameters. The comparison is closed loop on tests 1-6, and on tests 1-3 with their pushes doubled "
            "and tripled (x2, x3), over the whole of each run. Where the plate drops away faster than the ball "
            "can fall, the ball leaves the surface in both: the derivation's flight phase (the ball free, its spin "
            "kept) and MuJoCo's free body; it lands by the same contact law (<code>models.contact</code>: rolling "
            "re-established, restitution from <code>[contact]</code>, 0 by default). Where one plant keeps the "
            "ball and the other loses it, the deviation is taken up to the loss.</p>"
            + table + figs + sens)


def hmi_section(ctx: Context) -> str:
    """Fig. 23 and what it shows; where no browser was at hand, why there is no picture."""
    h = ctx.hmi
    if not h:
        return ""
    head = "<h2>The HMI (Fig. 23)</h2>"
    if not h.get("screenshot"):
        return head + f"<p>Not photographed: {html.escape(h.get('note', ''))}.</p>"
    err = math.hypot(h["x_m"] - h["x_ref_m"], h["y_m"] - h["y_ref_m"]) * 1e3
    text = ("Our counterpart of the paper's HMI: <code>ballplate hmi</code> serves the live simulation to a "
            "browser, with the reference and the outer "
            "gains by knob or typed, presets, pushes and periodic disturbances, the mechanism in 3-D (base, universal "
            "joint, both driving links and couplers, from the multibody model's geometry; a x5 tilt view), and scopes "
            f"of 5, 10 or 30 s that can be frozen. When the picture was taken, {h['t_s'] - h['step_at_s']:.1f} s after "
            f"the step, the ball was {err:.1f} mm from its reference.")
    return head + f"<p>{text}</p>" + "".join(img(p, ctx.captions) for p in ctx.figures.get("hmi", []))


def _push_summary() -> str:
    from ..sim.scenario import load_scenario
    parts = []
    for name in TESTS:
        sc = load_scenario(name)
        f = max(math.hypot(p.fx, p.fy) for p in sc.pushes)
        parts.append(f"{name} {len(sc.pushes)} x {f:.2g} N for {sc.pushes[0].duration:g} s")
    return "; ".join(parts)


def controllers_section(ctx: Context) -> str:
    rows = ctx.controllers
    if not rows:
        return ""
    def f(v, fmt="{:.2f}"):
        return "-" if v is None else fmt.format(v)
    body = "".join(
        f"<tr><td><b>{html.escape(n)}</b></td><td>{f(r['settling_time_s'])}</td><td>{f(r['overshoot_pct'], '{:.1f}')}</td>"
        f"<td>{', '.join(f(v, '{:.1f}') for v in r['push_peaks_mm'])}</td><td>{', '.join(f(v) for v in r['recovery_s'])}</td>"
        f"<td>{f(r['max_voltage_v'], '{:.1f}')} / {f(r['rms_voltage_v'])}</td><td>{f(r['motor_ripple_deg'])}</td>"
        f"<td>{f(r['ball_ripple_mm'], '{:.3f}')}</td><td>{f(r['max_motor_angle_deg'], '{:.1f}')}</td>"
        f"<td>{html.escape(r['stability'])}</td></tr>" for n, r in rows.items())
    fold = next(iter(rows.values())).get("fold_angle_deg")
    pid = rows.get("pid", {}).get("design", {})
    return ("<h2>Controllers on the real mechanism: paper, pid, lqr, mpc</h2><p>Test 1 on the multibody plant with "
            "the datasheet's motor friction. <b>paper</b> is §IV-E exactly; <b>pid</b> is the same pole placement "
            f"with the inner loop designed on {html.escape(str(pid.get('inner_plant', 'the loaded motor')))}, "
            f"inner spec {html.escape(str(pid.get('inner_spec', '')))}, outer spec "
            f"{html.escape(str(pid.get('outer_spec', '')))}, set-point weight 0 and θ_ref's rate limited to "
            f"{f(pid.get('outer_rate_limit'), '{:g}')} rad/s (so a push's kick cannot whip the plate off the "
            "ball); <b>lqr</b> is an LQR with integral action and a "
            "Kalman filter that also estimates the shaft's friction torque; <b>mpc</b> is that LQR plus, every "
            "sample, the least correction that keeps the predicted motor angle, tilt rate, ball and voltage "
            "inside the limits of <code>[mpc]</code> (a QP; where no limit binds it is the LQR). Ripple: peak to peak over the 2 s "
            "before the first push.</p><table><tr><th>controller</th><th>settling x [s]</th><th>overshoot x [%]"
            "</th><th>push peaks [mm]</th><th>recovery [s]</th><th>|V| max / rms [V]</th><th>motor ripple [deg]"
            f"</th><th>ball ripple [mm]</th><th>max |θ| [deg] (folds at {f(fold, '{:.1f}')})</th><th>verdict</th></tr>"
            + body + "</table>"
            + "".join(img(p_, ctx.captions) for p_ in ctx.figures.get("controllers", []))
            + _limits_table(ctx))


def _limits_table(ctx: Context) -> str:
    lim = ctx.controller_limits
    if not lim:
        return ""
    def f(v, fmt="{:.1f}"):
        return "-" if v is None else fmt.format(v)
    body = "".join(
        f"<tr><td><b>{html.escape(n)}</b></td><td>{f(r['max_motor_angle_deg'])}</td><td>{f(r['max_tilt_deg'])}</td>"
        f"<td>{r['hops']} / {f(r['max_hop_height_mm'], '{:.2f}')}</td><td>{'yes' if r['ball_on_plate'] else 'no'}</td>"
        f"<td>{', '.join(f(v) for v in r['push_peaks_mm'])}</td>"
        f"<td>{', '.join('-' if v is None else f'{v:.2f}' for v in r['recovery_s'])}</td>"
        f"<td>{html.escape(r['stability'])}</td></tr>" for n, r in lim["rows"].items())
    return (f"<h3>Their limits: {html.escape(lim['scenario'])} on the multibody plant</h3><p>The paper's limiting "
            f"case (reference 75, -75 mm, three 0.1 N pushes), {lim['duration_s']:.0f} s, datasheet friction: what "
            f"each controller asks of the mechanism. The MPC's limits: |θ| ≤ {lim['motor_angle_limit_deg']:g}° and "
            f"tilt ≤ {lim['tilt_limit_deg']:g}° (<code>[mpc]</code>); the linkage folds at "
            f"{lim['fold_angle_deg']:.1f}°. Measured at every sample of the run.</p><table><tr><th>controller</th>"
            "<th>max |θ| [deg]</th><th>max tilt [deg]</th><th>hops / highest [mm]</th><th>ball kept</th>"
            "<th>push peaks [mm]</th><th>recovery [s]</th><th>verdict</th></tr>" + body + "</table>"
            + "".join(img(p_, ctx.captions) for p_ in ctx.figures.get("controller_limits", [])))


def learned_section(ctx: Context) -> str:
    ld = ctx.learned
    if not ld:
        return ""
    def f(v, fmt="{:.2f}"):
        return "-" if v is None else fmt.format(v)
    trs = ""
    for test, by in ld["tests"].items():
        for name, r in by.items():
            trs += (f"<tr><td>{test}</td><td><b>{html.escape(name)}</b></td><td>{r['ball_on_plate']}</td>"
                    f"<td>{html.escape(r['stability'])}</td><td>{f(r['settling_s'])}</td><td>{f(r['error_before_push_mm'], '{:.2f}')}</td>"
                    f"<td>{', '.join(f(v, '{:.1f}') for v in r['push_peaks_mm'])}</td></tr>")
    t = ld["training"]
    return ("<h2>A learned controller beside them</h2><p>A linear policy of motor-angle references at 100 Hz, trained "
            f"by augmented random search on test 1 (nonlinear plant, BallPlate-v0's vector environment): "
            f"{t['iterations']} iterations, {t['env_steps']:,} environment steps, {t['training_s']:.0f} s; "
            "tests 2 and 3 are new to it. Nonlinear plant, datasheet friction."
            + (" Quick mode: 5 iterations only, so the policy is barely trained (the path is checked, not the "
               "result); run without --quick for the trained one." if ctx.quick else "")
            + "</p><table><tr><th>test</th>"
            "<th>controller</th><th>ball on plate</th><th>verdict</th><th>settling [s]</th><th>error before the "
            "first push [mm]</th><th>push peaks [mm]</th></tr>" + trs + "</table>")
