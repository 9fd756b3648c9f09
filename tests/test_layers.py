"""The checks of the code itself: the layering, enforced by import-linter (contracts in
pyproject.toml: each layer imports only those below it, and no sibling modules import each other in a
cycle), ruff (pyflakes and the imports' order) and mypy (the hand-written code), each shown able to
fail."""

import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def test_import_linter_contracts_hold():
    r = subprocess.run([sys.executable, "-c", "import sys; from importlinter.cli import lint_imports_command; "
                        "sys.exit(lint_imports_command())"], cwd=ROOT, capture_output=True, text=True)
    assert r.returncode == 0, r.stdout[-3000:] + r.stderr[-2000:]
    assert "2 kept, 0 broken" in r.stdout


def test_the_contract_catches_a_layer_violation(tmp_path):
    # break the layering in a copy and watch the same contract fail (so the test above can fail)
    import shutil
    src = tmp_path / "src"
    shutil.copytree(ROOT / "src" / "ballplate", src / "ballplate")
    shutil.copy(ROOT / "pyproject.toml", tmp_path / "pyproject.toml")
    bad = src / "ballplate" / "models" / "friction.py"
    bad.write_text(bad.read_text() + "\nfrom ..sim import loop  # noqa\n")
    r = subprocess.run([sys.executable, "-c", "import sys; sys.path.insert(0, 'src'); "
                        "from importlinter.cli import lint_imports_command; sys.exit(lint_imports_command())"],
                       cwd=tmp_path, capture_output=True, text=True)
    assert r.returncode != 0
    assert "ballplate.models is not allowed to import ballplate.sim" in r.stdout


def test_ruff_finds_nothing():
    # pyflakes' checks ([tool.ruff.lint] in pyproject.toml): an undefined name, an unused import
    r = subprocess.run([sys.executable, "-m", "ruff", "check", "src", "tests"], cwd=ROOT, capture_output=True,
                       text=True)
    assert r.returncode == 0, r.stdout[-3000:] + r.stderr[-1000:]


def test_ruff_would_see_an_undefined_name(tmp_path):
    (tmp_path / "bad.py").write_text("def f():\n    return undefined_name\n")
    r = subprocess.run([sys.executable, "-m", "ruff", "check", "--config", str(ROOT / "pyproject.toml"), "bad.py"],
                       cwd=tmp_path, capture_output=True, text=True)
    assert r.returncode == 1 and "F821" in r.stdout


def test_mypy_finds_nothing():
    # [tool.mypy] in pyproject.toml: the hand-written package (models/eom.py, generated, exempt)
    r = subprocess.run([sys.executable, "-m", "mypy"], cwd=ROOT, capture_output=True, text=True)
    assert r.returncode == 0, r.stdout[-3000:] + r.stderr[-1000:]


def test_mypy_would_see_a_wrong_type(tmp_path):
    # the configuration above, on a file that passes an optional where a number is required
    (tmp_path / "bad.py").write_text("def f(x: float | None) -> float:\n    return x + 1.0\n")
    r = subprocess.run([sys.executable, "-m", "mypy", "--config-file", str(ROOT / "pyproject.toml"), "bad.py"],
                       cwd=tmp_path, capture_output=True, text=True)
    assert r.returncode == 1 and "bad.py:2: error" in r.stdout, r.stdout
