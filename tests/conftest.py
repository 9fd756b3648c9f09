import os
import subprocess
import sys

# offscreen rendering, decided before anything imports mujoco (a test module may import it first)
os.environ.setdefault("MUJOCO_GL", "osmesa")

import pytest


@pytest.fixture
def run_cli():
    """Run the installed CLI in a subprocess: (returncode, stdout, stderr)."""
    def run(*args, timeout=120):
        r = subprocess.run([sys.executable, "-m", "ballplate.cli", *args], capture_output=True, text=True,
                           timeout=timeout)
        return r.returncode, r.stdout, r.stderr
    return run


def pytest_sessionfinish(session, exitstatus):
    """In CI (``BALLPLATE_NO_SKIPS=1``, set by ``.ci/run``, which installs the compiler, the renderer
    and chromium) a skipped test is a failure: a skip there means a check that did not run."""
    if os.environ.get("BALLPLATE_NO_SKIPS") != "1":
        return
    reporter = session.config.pluginmanager.get_plugin("terminalreporter")
    skipped = reporter.stats.get("skipped", []) if reporter else []
    if skipped and session.exitstatus == 0:
        reporter.write_line(f"BALLPLATE_NO_SKIPS: {len(skipped)} test(s) skipped; none may be in CI", red=True)
        session.exitstatus = 1
