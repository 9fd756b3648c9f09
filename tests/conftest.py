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
