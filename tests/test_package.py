"""The package people install: the wheel holds every file the package reads, one version everywhere."""

import shutil
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest

import ballplate

ROOT = Path(__file__).resolve().parents[1]
PACKAGE = ROOT / "src" / "ballplate"


def _wheel(tmp_path) -> zipfile.ZipFile:
    # from a clean copy of what a release is built from: an editable install's egg-info in the tree
    # lists every file already, and would hide a package-data pattern missing from pyproject.toml
    src = tmp_path / "src"
    shutil.copytree(ROOT / "src", src / "src", ignore=shutil.ignore_patterns("*.egg-info", "__pycache__"))
    for f in ("pyproject.toml", "README.md"):
        shutil.copy(ROOT / f, src / f)
    r = subprocess.run([sys.executable, "-m", "pip", "wheel", str(src), "--no-deps", "-q", "-w", str(tmp_path)],
                       capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, r.stderr[-3000:]
    (whl,) = tmp_path.glob("ballplate-*.whl")
    return zipfile.ZipFile(whl)


@pytest.mark.slow
def test_the_wheel_holds_every_file_of_the_package(tmp_path):
    z = _wheel(tmp_path)
    names = set(z.namelist())
    # every file under src/ballplate (data files too: the scenarios) is in the wheel, where the
    # package reads it; a package-data pattern left out of pyproject.toml fails here, not at a user's
    want = {"ballplate/" + f.relative_to(PACKAGE).as_posix() for f in PACKAGE.rglob("*")
            if f.is_file() and "__pycache__" not in f.parts and f.suffix != ".pyc"}
    assert want - names == set()
    assert any(n.startswith("ballplate/scenarios/") and n.endswith(".toml") for n in names)
    assert not any(n.startswith("tests/") for n in names)
    # one version: the wheel's is the package's (pyproject.toml reads it from ballplate.__version__)
    meta = next(n for n in names if n.endswith(".dist-info/METADATA"))
    assert f"Version: {ballplate.__version__}\n" in z.read(meta).decode()
    eps = z.read(next(n for n in names if n.endswith(".dist-info/entry_points.txt"))).decode()
    assert "ballplate = ballplate.cli:main" in eps


def test_the_public_api_is_the_package_root_and_loads_on_use():
    import inspect
    for name in ballplate.__all__:
        obj = getattr(ballplate, name)
        if callable(obj):
            assert inspect.getdoc(obj), name   # every public function and class says what it does
    assert ballplate.simulate is __import__("ballplate.sim.runner", fromlist=["simulate"]).simulate
    # no public name is also a subpackage's (an import of the subpackage would replace it)
    import pkgutil
    assert not set(ballplate.__all__) & {m.name for m in pkgutil.iter_modules(ballplate.__path__)}
    # `import ballplate` (and so the CLI's start) loads none of the heavy libraries
    code = "import sys, ballplate; print(sorted(m for m in ('numba', 'mujoco', 'control', 'nicegui') if m in sys.modules))"
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert r.returncode == 0 and r.stdout.strip() == "[]", r.stdout + r.stderr


def test_every_function_of_the_public_api_is_typed():
    """Each function of ``ballplate.__all__`` and each public method of its classes annotates every
    parameter and its return (mypy checks the bodies; this keeps the signatures a user reads typed)."""
    import inspect

    import ballplate
    untyped = []
    for name in ballplate.__all__:
        obj = getattr(ballplate, name)
        if inspect.isfunction(obj):
            fns = [(name, obj)]
        elif inspect.isclass(obj):   # its methods, and its properties' getters
            fns = [(f"{name}.{m}", f.fget if isinstance(f, property) else f) for m, f in vars(obj).items()
                   if not m.startswith("_") and (inspect.isfunction(f) or isinstance(f, property))]
        else:
            continue
        for qual, f in fns:
            sig = inspect.signature(f)
            bare = [p.name for p in sig.parameters.values() if p.name not in ("self", "cls")
                    and p.annotation is inspect.Parameter.empty and p.kind not in (p.VAR_POSITIONAL, p.VAR_KEYWORD)]
            if bare or sig.return_annotation is inspect.Signature.empty:
                untyped.append(f"{qual}({', '.join(bare)})")
    assert not untyped, untyped
