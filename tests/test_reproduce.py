"""A reduced `ballplate reproduce` (shortened runs, small videos), its results.json checked row by row."""

import json
import os
import re
import shutil
import subprocess
import sys
from pathlib import Path

import pytest
from images import assert_png, assert_video

from ballplate import paper
from ballplate.report.reproduce import reproduce

pytestmark = pytest.mark.slow   # every test reads one `reproduce --quick` run (about 60 s)

ROOT = Path(__file__).resolve().parents[1]
STATUSES = {"match", "differs", "holds", "fails", "error", "input"}


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    out = tmp_path_factory.mktemp("report")
    res = reproduce(out, quick=True, progress=False)
    return out, res, {r["quantity"]: r for r in res["comparisons"]}


def test_no_step_failed(run):
    _, res, _ = run
    assert res["failed_steps"] == []


def test_every_row_has_paper_measured_status(run):
    _, res, rows = run
    assert len(res["comparisons"]) >= 25
    for r in res["comparisons"]:
        assert set(r) == {"quantity", "paper", "measured", "unit", "status", "note", "criterion"}
        assert r["status"] in STATUSES and r["status"] != "error", r
        assert r["criterion"], f"every verdict states what decided it: {r['quantity']}"
        assert r["paper"] is not None and r["measured"] is not None, r
        if r["status"] in ("differs", "fails"):
            assert r["note"], f"a mismatch needs its explanation: {r['quantity']}"


def test_design_rows_match_the_paper(run):
    _, _, rows = run
    for loop in ("inner", "outer"):
        for k in ("KP", "KI", "KD"):
            r = rows[f"{loop} loop {k} (eq. {'30' if loop == 'inner' else '35'})"]
            assert r["status"] == "match"
            assert r["measured"] == pytest.approx(r["paper"], rel=2e-3)
    assert rows["outer loop desired polynomial (eq. 33)"]["measured"] == pytest.approx(paper.OUTER["poly"], rel=2e-3)
    assert rows["ball plant gain 5gd/(7L), eq. (34)-(35)"]["status"] == "match"


def test_validation_rows(run):
    _, _, rows = run
    r = rows["plant validation max error, multibody vs eq. (21) (Fig. 24b)"]
    assert r["paper"] == 2.5 and 0 < r["measured"] < 0.5
    g = rows["identified motor gain (eq. 23)"]
    p = rows["identified motor pole (eq. 23)"]
    assert g["paper"] == 1796.0 and p["paper"] == 61.41
    assert 55 < p["measured"] < 65 and 1600 < g["measured"] < 1900
    assert 95 < rows["identification best fit (Fig. 25)"]["measured"] <= 100


def test_test_claim_rows(run):
    _, _, rows = run
    for plant in ("multibody", "nonlinear"):
        for name in ("test1", "test2", "test3"):
            r = rows[f"{name} ({plant}): settles in less than 5 s (§VI)"]
            assert r["status"] == "holds" and r["measured"] < 5.0
            assert rows[f"{name} ({plant}): reaches its reference (§VI)"]["measured"] < 1.0
        assert rows[f"test5 ({plant}): at the verge of destabilising (Fig. 33)"]["status"] == "holds"
        assert rows[f"test6 ({plant}): fast underdamped, overshoots (Fig. 34)"]["status"] == "holds"


def test_report_is_self_contained(run):
    out, _, _ = run
    html = (out / "report.html").read_text()
    assert "Discussion" in html and html.count("data:image/png;base64,") >= 10
    assert not re.search(r'src="https?://', html)   # nothing fetched from the network
    assert json.loads((out / "results.json").read_text())["comparisons"]
    for f in ("fig24_plant_validation.png", "fig25_motor_identification.png", "fig29_test1_multibody.png",
              "video_tests_1-3.mp4", "video_tests_4-6.mp4"):
        (assert_video if f.endswith(".mp4") else assert_png)(out / f)


def test_the_hmi_is_photographed(run):
    # a real picture of the page (not blank, its viewport's size), and the very file in the report
    import base64

    import numpy as np
    from PIL import Image
    out, res, _ = run
    png = out / "fig23_hmi.png"
    img = np.asarray(Image.open(png).convert("RGB"), dtype=float)
    assert img.shape == (900, 1280, 3) and png.stat().st_size > 30_000
    assert img.std() > 20 and len(np.unique(img.reshape(-1, 3)[::97], axis=0)) > 200
    html = (out / "report.html").read_text()
    assert base64.b64encode(png.read_bytes()).decode() in html and "Fig. 23 - the ballplate HMI" in html
    assert res["hmi"]["screenshot"] == "fig23_hmi.png" and abs(res["hmi"]["x_m"] - res["hmi"]["x_ref_m"]) < 0.03


def test_no_browser_no_picture_and_the_report_says_why(tmp_path, monkeypatch):
    from ballplate.report import reproduce as R
    from ballplate.report import steps
    monkeypatch.setenv("BALLPLATE_CHROMIUM", str(tmp_path / "no-chromium-here"))
    res = R.reproduce(tmp_path, quick=True, progress=False, steps=[("the HMI, photographed (Fig. 23)", steps.step_hmi)])
    assert res["failed_steps"] == [] and res["hmi"]["screenshot"] is None
    assert "chromium not found" in res["hmi"]["note"] and not (tmp_path / "fig23_hmi.png").exists()
    assert "Not photographed: chromium not found" in (tmp_path / "report.html").read_text()


def test_a_failing_step_is_reported_and_the_rest_runs(tmp_path):
    from ballplate.report import reproduce as R
    from ballplate.report import steps as S

    def broken(ctx):
        raise RuntimeError("simulated failure")
    steps = [("parameters and models (§IV-B)", S.step_models), ("plant validation (Fig. 24)", broken),
             ("control design (eq. 25-35) and loop analysis", S.step_design)]
    res = R.reproduce(tmp_path, quick=True, progress=False, steps=steps)
    assert res["failed_steps"] == [{"step": "plant validation (Fig. 24)", "error": "RuntimeError: simulated failure"}]
    rows = {r["quantity"]: r for r in res["comparisons"]}
    assert rows["outer loop KP (eq. 35)"]["status"] == "match"          # the steps after it ran
    assert rows["plant validation"]["status"] == "error"               # its rows say why they are missing
    html = (tmp_path / "report.html").read_text()
    assert "Steps that failed" in html and "simulated failure" in html


def test_a_claim_states_its_threshold_in_numbers(run):
    _, _, rows = run
    fig27 = rows["the motor tf reproduces the motor's speed and angle (Fig. 27)"]
    assert fig27["status"] == "holds"
    # 5 % of the final speed (about 350 rad/s) and 1 % of the final angle, as numbers in the criterion
    assert re.search(r"< 5 % of the final speed \(17\.\d rad/s\)", fig27["criterion"]), fig27["criterion"]
    assert fig27["measured"]["max_speed_error_rad_s"] < 17.5
    r = rows["test1 (multibody): settles in less than 5 s (§VI)"]
    assert "< 5 s" in r["criterion"] and "1 s before the first push" in r["criterion"]
    assert "within 0.2 % of the paper's" == rows["outer loop KP (eq. 35)"]["criterion"]


def test_input_rows_are_not_counted_as_matches(run):
    _, _, rows = run
    for q in ("back-EMF constant (Table II)", "rotor inertia (Table II)", "armature resistance (Table II)",
              "ball mass (Table I)", "coupler l (Table I)", "plate 200 x 200 mm (§IV-A)"):
        assert rows[q]["status"] == "input"


def test_table_i_is_read_back_from_the_model():
    # a parameter set that is not Table I must show up as "differs" (the rows read the compiled model)
    from ballplate.params import default_params
    from ballplate.report.steps import table_i_in_the_models as _table_i_in_the_models
    t = _table_i_in_the_models(default_params().with_overrides({"linkage": {"coupler": 0.035}}))
    assert t["coupler"] == pytest.approx(0.035) and t["lever_arm"] == pytest.approx(paper.TABLE_I["lever_arm"])


def test_discussion_follows_the_numbers():
    # the prose is built from the run: change a result and the sentence changes with it
    from ballplate.design import Gains, analyze_outer_gains, design_cascade
    from ballplate.report.context import Context
    from ballplate.report.sections import discussion
    d = design_cascade()
    d["tuned"] = {n: analyze_outer_gains(Gains(*g)) for n, g in paper.TUNED_GAINS.items()}
    text = " ".join(discussion(Context(design=d)))
    assert "agree with the paper within 0.038 %" in text
    d["outer"]["kp"] *= 1.05
    assert "agree with the paper within 5 %" in " ".join(discussion(Context(design=d)))


def test_cli_exit_codes(tmp_path, monkeypatch):
    # a failed step exits 1; --strict also exits 1 on failing rows
    from ballplate import cli
    from ballplate.report import reproduce as R

    def fake(out, **kw):
        (out / "report.html").write_text("x")
        return {"comparisons": [{"status": "fails"}], "failed_steps": [], "elapsed_s": 0.0}
    monkeypatch.setattr(R, "reproduce", fake)
    assert cli.main(["reproduce", "--out", str(tmp_path / "a")]) == 0
    assert cli.main(["reproduce", "--out", str(tmp_path / "b"), "--strict"]) == 1

    def failing(out, **kw):
        return {"comparisons": [], "failed_steps": [{"step": "s", "error": "e"}], "elapsed_s": 0.0}
    monkeypatch.setattr(R, "reproduce", failing)
    assert cli.main(["reproduce", "--out", str(tmp_path / "c")]) == 1


def test_the_report_follows_a_path_with_and_without_feedforward(run):
    out, res, _ = run
    rows = res["paths"]
    assert {(r["controller"], r["feedforward"]) for r in rows} == {("pid", True), ("pid", False), ("lqr", True),
                                                                   ("lqr", False)}
    for c in ("pid", "lqr"):
        on = next(r for r in rows if r["controller"] == c and r["feedforward"])
        off = next(r for r in rows if r["controller"] == c and not r["feedforward"])
        assert on["stability"] == "tracking" and 3 * on["rms_mm"] <= off["rms_mm"]
    html = (out / "report.html").read_text()
    assert "Paths: following a circle" in html and "the error falls by" in html


def test_results_list_every_figure_with_its_caption(run):
    out, res, _ = run
    figs = [f for fs in res["figures"].values() for f in fs]
    assert len(figs) >= 20 and {"plant", "motor", "tests_multibody", "tests_nonlinear"} <= set(res["figures"])
    for f in figs:
        assert (out / f["file"]).is_file() and f["caption"] and f["caption"] != Path(f["file"]).stem.replace("_", " ")


def _build_docs(root: Path, report: Path, site: Path):
    env = dict(os.environ, BALLPLATE_DOCS_REPORT=str(report), NO_MKDOCS_2_WARNING="1")
    return subprocess.run([sys.executable, "-m", "mkdocs", "build", "--strict", "-d", str(site)], cwd=root, env=env,
                          capture_output=True, text=True, timeout=600)


def test_the_docs_build_without_a_warning_and_reference_everything(run, tmp_path):
    out, res, _ = run
    site = tmp_path / "site"
    r = _build_docs(ROOT, out, site)
    assert r.returncode == 0, r.stdout[-3000:] + r.stderr[-3000:]
    assert "WARNING" not in r.stderr, r.stderr[-3000:]
    api = (site / "reference" / "api" / "index.html").read_text()
    import ballplate
    for name in set(ballplate.__all__) - {"__version__"}:
        assert re.search(rf'id="ballplate(\.\w+)*\.{name}"', api), f"{name} is not in the API reference"
    cli = (site / "reference" / "cli" / "index.html").read_text()
    from ballplate.cli import build_parser
    commands = next(a for a in build_parser()._actions if a.dest == "command").choices
    for name in commands:
        assert f"usage: ballplate {name}" in cli, f"ballplate {name} is not in the CLI reference"
    gallery = (site / "gallery" / "index.html").read_text()
    for f in (f for fs in res["figures"].values() for f in fs):
        assert (site / "gallery" / f["file"]).is_file() and f'src="{f["file"]}"' in gallery
    for page in ("index", "getting-started", "concepts/plants", "how-to/tune", "tutorials", "changelog"):
        assert (site / page / "index.html").is_file() if page != "index" else (site / "index.html").is_file()
    assert "fonts.googleapis" not in (site / "index.html").read_text()       # offline: no web fonts


def test_a_broken_link_fails_the_docs_build(run, tmp_path):
    # the same build on a copy whose home page links a page that does not exist
    out, _, _ = run
    copy = tmp_path / "repo"
    for part in ("docs", "src"):
        shutil.copytree(ROOT / part, copy / part, ignore=shutil.ignore_patterns("__pycache__"))
    for f in ("mkdocs.yml", "README.md", "CHANGELOG.md"):
        shutil.copy(ROOT / f, copy / f)
    (copy / "docs" / "index.md").write_text((copy / "docs" / "index.md").read_text() + "\n[gone](no-such-page.md)\n")
    r = _build_docs(copy, out, tmp_path / "site")
    assert r.returncode != 0 and "no-such-page.md" in r.stdout + r.stderr


def test_the_report_runs_the_mechanism_on_rc_servos(run):
    """The hobby-rig section: pid and lqr on MG996R servos, both plants, the ball kept, the two plants
    within 0.5 mm of each other at every sample, the lqr sampling once per RC frame; its figure drawn."""
    out, res, _ = run
    s = res["servo"]
    assert {(r["controller"], r["plant"]) for r in s["rows"]} == {(c, pl) for c in ("pid", "lqr")
                                                                   for pl in ("nonlinear", "multibody")}
    for r in s["rows"]:
        assert r["ball_on_plate"] and r["plants_max_deviation_mm"] < 0.5 and r["command_rate_hz"] == 50.0
        assert 0.0 < r["max_tilt_deg"] < 15.0 and r["max_tilt_rate_deg_s"] > 0.0
    assert all(r["sample_time_s"] == pytest.approx(0.02) for r in s["rows"] if r["controller"] == "lqr")
    assert "A hobby rig: the mechanism on MG996R servos" in (out / "report.html").read_text()
    assert_png(out / "servo_test1.png")
    # the three-arm plate (Project Moab): pid and lqr, both plants, kept, within 1 mm per axis
    t = s["three_arm"]
    assert {(r["controller"], r["plant"]) for r in t["rows"]} == {(c, pl) for c in ("pid", "lqr")
                                                                   for pl in ("nonlinear", "multibody")}
    for r in t["rows"]:
        assert r["ball_on_plate"] and max(r["plants_max_deviation_mm"]) < 1.0
        assert 0.0 < r["max_tilt_deg"] < 23.0 and r["max_arm_rate_deg_s"] > 0.0
    assert "The three-arm plate: Project Moab" in (out / "report.html").read_text()
    assert_png(out / "three_arm_moab.png")
