import os
import subprocess
import sys
from pathlib import Path

# offscreen rendering, decided before anything imports mujoco (a test module may import it first)
os.environ.setdefault("MUJOCO_GL", "osmesa")

import hmi_web  # noqa: E402  (tests/: the HMI tests' helpers)
import pytest

#: commands run in a subprocess even by ``run_cli``: a refusal of ``hmi`` that regressed would serve
#: forever inside the test's process, where no timeout can stop it
_IN_A_PROCESS = frozenset({"hmi"})


def _first_compile_note(line: str) -> bool:
    # a subprocess with a warm cache never writes it; in this process it depends on what ran before
    return line.startswith("ballplate: compiling")


@pytest.fixture
def run_cli(capsys):
    """The CLI: (returncode, stdout, stderr). In this process (``ballplate.cli.main``), since a subprocess
    costs ~9 s of imports on a slow 2-core machine and ~45 tests call it; in a subprocess (the installed
    CLI, ``python -m ballplate.cli``) when ``timeout`` is given (a call that could block: a FIFO) or the
    command is in :data:`_IN_A_PROCESS`."""
    def run(*args, timeout=None):
        if timeout is not None or (args and args[0] in _IN_A_PROCESS):
            r = subprocess.run([sys.executable, "-m", "ballplate.cli", *args], capture_output=True, text=True,
                               timeout=timeout or 120)
            return r.returncode, r.stdout, r.stderr
        from ballplate.cli import main
        capsys.readouterr()          # what the test printed before is not the command's
        try:
            rc = main(list(args))
        except SystemExit as exc:    # argparse: --help, --version, a usage error
            rc = exc.code if isinstance(exc.code, int) else (0 if exc.code is None else 1)
        out, err = capsys.readouterr()
        err = "".join(ln for ln in err.splitlines(keepends=True) if not _first_compile_note(ln))
        return rc, out, err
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


# the HMI's real server and Debian's chromium, one of each per test module that asks (tests/hmi_web.py)
@pytest.fixture(scope="module")
def server():
    proc, url = hmi_web.start_server()
    yield url
    assert proc.poll() is None, "the HMI server died: " + Path(proc.log_path).read_text()[-2000:]
    hmi_web.stop_server(proc)


class PatientBrowser:
    """The browser, each page it opens given the tests' patience (``hmi_web.PATIENCE_S``) for navigation
    and actions instead of playwright's 30 s, and kept to be closed after its test (:func:`_pages_closed`)
    whether the test passed or not: a page that a failed test left open keeps its socket, and a server
    serving it on a loaded 2-core machine starves the module's next tests."""

    def __init__(self, b) -> None:
        self._b = b
        self.pages: list = []

    def new_page(self, **kw):
        page = self._b.new_page(**kw)
        page.set_default_timeout(hmi_web.PATIENCE_S * 1000.0)
        self.pages.append(page)
        return page

    def close_pages(self) -> None:
        for page in self.pages:
            if not page.is_closed():
                page.close()
        self.pages = []

    def __getattr__(self, name):
        return getattr(self._b, name)


@pytest.fixture(scope="module")
def browser():
    if not os.path.exists(hmi_web.CHROMIUM):
        pytest.skip("Debian's chromium is not installed (apt-get install chromium)")
    from playwright.sync_api import sync_playwright
    with sync_playwright() as p:
        b = p.chromium.launch(executable_path=hmi_web.CHROMIUM, args=[
            "--no-sandbox", "--disable-gpu", "--disable-background-networking", "--disable-component-update",
            "--disable-sync", "--no-first-run"])
        yield PatientBrowser(b)
        b.close()


@pytest.fixture(autouse=True)
def _pages_closed(request):
    """After a test that used the browser, every page it opened is closed (:class:`PatientBrowser`)."""
    yield
    if "browser" in request.fixturenames:
        request.getfixturevalue("browser").close_pages()
