import subprocess
import sys

import pytest


@pytest.fixture
def run_cli():
    """Run the installed CLI in a subprocess: (returncode, stdout, stderr)."""
    def run(*args, timeout=120):
        r = subprocess.run([sys.executable, "-m", "ballplate.cli", *args], capture_output=True, text=True,
                           timeout=timeout)
        return r.returncode, r.stdout, r.stderr
    return run
