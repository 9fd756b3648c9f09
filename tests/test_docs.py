"""The how-to guides' commands run as written (``docs/how-to/*.md``: every ``bash`` block of a page, in
order, in a fresh folder, as a user would paste them), so that the guides cannot rot. The site's
build is tested with the report it shows (``tests/test_reproduce.py``)."""

import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
HOWTO = sorted((ROOT / "docs" / "how-to").glob("*.md"))
BLOCK = re.compile(r"^```bash\n(.*?)^```", re.M | re.S)


def test_every_how_to_of_the_nav_has_commands():
    nav = (ROOT / "mkdocs.yml").read_text()
    assert {p.name for p in HOWTO} == set(re.findall(r"how-to/([\w-]+\.md)", nav))
    for p in HOWTO:
        assert BLOCK.findall(p.read_text()), f"{p.name}: no bash block to run"


@pytest.mark.slow
@pytest.mark.parametrize("page", HOWTO, ids=lambda p: p.stem)
def test_a_how_to_runs_as_written(page, tmp_path):
    script = "\n".join(BLOCK.findall(page.read_text()))
    env = dict(os.environ, PATH=f"{Path(sys.executable).parent}{os.pathsep}{os.environ['PATH']}")
    r = subprocess.run(["bash", "-euo", "pipefail", "-c", script], cwd=tmp_path, env=env, capture_output=True,
                       text=True, timeout=600)
    assert r.returncode == 0, f"{page.name}:\n{r.stdout[-3000:]}\n{r.stderr[-3000:]}"


def test_the_scenario_reference_names_every_key_the_parser_reads():
    # docs/reference/scenarios.md renders sim.scenario's docstring: it must name each key KEYS accepts
    from ballplate.sim import scenario
    doc = scenario.__doc__
    for table, keys in scenario.KEYS.items():
        for k in keys:
            assert re.search(rf"\b{k}\b", doc), f"[{table or 'top'}] {k} is not in sim.scenario's docstring"
    assert "reference/scenarios.md" in (ROOT / "mkdocs.yml").read_text()
