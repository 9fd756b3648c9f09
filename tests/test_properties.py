"""Property-based: whatever a user writes into a params file, a scenario file or an API body, the
answer is a valid result or an InputError (422 on the API), never another exception; an accepted
override holds what was asked, and the file ``ballplate params`` writes reads back as the same set."""

import re
import tomllib
from dataclasses import fields

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from ballplate.errors import InputError
from ballplate.hmi.live import CONTROL_FIELDS, LiveSim
from ballplate.params import SECTIONS, default_params, is_number_field, load_params, params_toml
from ballplate.sim.scenario import scenario_from_dict

SETTINGS = settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])

# values of every TOML kind, including the awkward ones
scalars = st.one_of(st.none(), st.booleans(), st.integers(min_value=-10**500, max_value=10**500),
                    st.floats(allow_nan=True, allow_infinity=True), st.text(max_size=20))
values = st.recursive(scalars, lambda c: st.one_of(st.lists(c, max_size=3), st.dictionaries(st.text(max_size=8), c, max_size=3)),
                      max_leaves=8)

PARAM_KEYS = {s: list(v) for s, v in tomllib.loads(params_toml()).items()}


@st.composite
def params_docs(draw):
    doc = {}
    for sect in draw(st.lists(st.sampled_from(list(PARAM_KEYS) + ["bogus"]), max_size=3, unique=True)):
        keys = PARAM_KEYS.get(sect, ["x"]) + ["preset", "typo"]
        doc[sect] = {k: draw(values) for k in draw(st.lists(st.sampled_from(keys), max_size=3, unique=True))}
    if draw(st.booleans()):
        doc = draw(values)
    return doc


def _toml_value(v):
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, (int, float)):
        return repr(v) if v == v and abs(v) != float("inf") else ("nan" if v != v else ("inf" if v > 0 else "-inf"))
    if isinstance(v, str):
        return '"' + v.replace("\\\\", "\\\\\\\\").replace('"', '\\\\"').encode("unicode_escape").decode() + '"'
    return None


@SETTINGS
@given(params_docs())
def test_params_overrides_never_crash(doc):
    try:
        p = default_params().with_overrides(doc) if isinstance(doc, dict) else None
    except InputError as exc:
        assert "\n" not in str(exc)
        return
    if p is not None:
        assert p.ball.mass > 0


NUMBER_FIELDS = {(s, f.name): f.metadata for s in SECTIONS for f in fields(getattr(default_params(), s))
                 if is_number_field(f)}


@st.composite
def in_range_docs(draw):
    """Overrides inside each field's declared range, so that most are accepted (a few break a rule
    between fields: the geometry, a whole number, the camera and the panel)."""
    doc: dict = {}
    for s, k in draw(st.lists(st.sampled_from(sorted(NUMBER_FIELDS)), min_size=1, max_size=4, unique=True)):
        m = NUMBER_FIELDS[s, k]
        lo = m["min"] if m["min"] is not None else (1e-9 if m["positive"] else 0.0)
        hi = m["max"] if m["max"] is not None else 1e6
        doc.setdefault(s, {})[k] = draw(st.one_of(st.floats(lo, hi, exclude_min=m["positive"] and lo == 0.0),
                                                  st.sampled_from([lo, hi])))
    return doc


@SETTINGS
@given(in_range_docs())
def test_an_accepted_override_holds_what_was_asked_and_reads_back_from_its_file(tmp_path, doc):
    try:
        p = default_params().with_overrides(doc)
    except InputError as exc:
        field_name = re.match(r"^([a-z_]+)\.([a-z_0-9]+): ", str(exc))
        assert field_name and (field_name[1], field_name[2]) in NUMBER_FIELDS, str(exc)   # names a real field
        assert "\n" not in str(exc)
        return
    for s, kv in doc.items():
        for k, v in kv.items():
            assert getattr(getattr(p, s), k) == float(v), (s, k)
    f = tmp_path / "p.toml"
    f.write_text(params_toml(p))
    assert load_params(f) == p


@SETTINGS
@given(st.text(max_size=300))
def test_params_files_never_crash(tmp_path, text):
    f = tmp_path / "p.toml"
    f.write_text(text, encoding="utf-8")
    try:
        load_params(f)
    except InputError as exc:
        assert "\n" not in str(exc)


SCENARIO_KEYS = ["name", "description", "duration", "plant", "reference", "push", "gains", "controller", "oops"]


@st.composite
def scenario_docs(draw):
    doc = {}
    for k in draw(st.lists(st.sampled_from(SCENARIO_KEYS), max_size=6, unique=True)):
        if k == "reference":
            doc[k] = draw(st.one_of(values, st.lists(st.dictionaries(st.sampled_from(["t", "x", "y", "z"]), scalars,
                                                                    max_size=3), max_size=3)))
        elif k == "push":
            doc[k] = draw(st.one_of(values, st.lists(st.dictionaries(
                st.sampled_from(["t", "duration", "fx", "fy", "q"]), scalars, max_size=4), max_size=3)))
        elif k in ("gains", "controller"):
            doc[k] = draw(st.one_of(values, st.dictionaries(st.sampled_from(
                ["kp", "ki", "kd", "derivative", "filter_n", "outer_filter_n", "sample_time", "saturate"]), scalars,
                max_size=3)))
        else:
            doc[k] = draw(values)
    return doc


@SETTINGS
@given(scenario_docs())
def test_scenarios_never_crash(doc):
    try:
        sc = scenario_from_dict(doc, "s")
    except InputError as exc:
        assert "\n" not in str(exc)
        return
    assert sc.duration > 0 and sc.references


@pytest.fixture(scope="module")
def sim():
    return LiveSim()


@SETTINGS
@given(st.one_of(values, st.dictionaries(st.sampled_from(list(CONTROL_FIELDS) + ["nope"]), values, max_size=4)))
def test_api_bodies_never_crash(sim, body):
    try:
        sim.validate(body)
    except InputError as exc:
        assert "\n" not in str(exc)
