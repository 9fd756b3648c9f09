"""The kernel cache (``ballplate.jit``): each kernel is stamped by the sources it depends on.

Truth here is the package's own import graph, read independently of ``jit`` (importlib's module
objects after import), and numba's own cache machinery (which locator a kernel gets).
"""

from __future__ import annotations

import ast
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from ballplate import jit

pytestmark = pytest.mark.slow   # cold compiles in fresh caches (half a minute each)

PKG = Path(jit.__file__).resolve().parent


def _rel(paths) -> set[str]:
    return {str(Path(p).relative_to(PKG)) for p in paths}


def _uses_njit(path: Path) -> bool:
    tree = ast.parse(path.read_bytes())
    return any(isinstance(n, ast.Attribute) and n.attr == "njit" for n in ast.walk(tree))


def _imports_jit(path: Path) -> bool:
    tree = ast.parse(path.read_bytes())
    for n in ast.walk(tree):
        if isinstance(n, ast.ImportFrom) and (n.module == "jit" or (n.module is None and any(a.name == "jit" for a in n.names))):
            return True
    return False


def test_every_module_with_kernels_installs_the_cache_first():
    """A module that compiles kernels without importing ``ballplate.jit`` would get numba's own locator
    (stamped by its file alone: a stale kernel after an edit of what it calls)."""
    offenders = [str(f.relative_to(PKG)) for f in sorted(PKG.rglob("*.py"))
                 if f.name != "jit.py" and _uses_njit(f) and not _imports_jit(f)]
    assert offenders == []


def test_kernels_get_the_source_tree_locator():
    from ballplate.control import pid
    from ballplate.plants import compiled as pc
    from ballplate.sim import loop
    for kernel in (pc.plant_step, loop.run_compiled, pid.pid_reset):
        locator = kernel._cache._impl.locator
        assert isinstance(locator, jit.SourceTreeLocator)
        assert locator.get_source_stamp() == jit.source_stamp(Path(kernel.py_func.__code__.co_filename).resolve())


def test_dependencies_follow_the_imports_and_nothing_else():
    deps = _rel(jit.dependency_files(PKG / "plants" / "compiled.py"))
    # what compiled.py's kernels can call: its imports, transitively
    assert {"plants/compiled.py", "models/eom.py", "models/friction.py", "models/contact.py", "plants/trig.py",
            "jit.py"} <= deps
    # the HMI, the CLI and the report are no kernel's dependency
    for kernel_module in ("plants/compiled.py", "plants/lanes.py", "sim/loop.py", "gym/kernel.py", "control/pid.py"):
        d = _rel(jit.dependency_files(PKG / kernel_module))
        assert not {f for f in d if f.startswith(("hmi/", "report/", "cli"))}, kernel_module
    # friction reaches the plants, the loops and the Gymnasium kernel, and not the controllers
    using_friction = {m for m in ("plants/compiled.py", "plants/lanes.py", "sim/loop.py", "gym/kernel.py",
                                  "control/pid.py", "control/lqr.py", "control/hardware.py")
                      if "models/friction.py" in _rel(jit.dependency_files(PKG / m))}
    assert using_friction == {"plants/compiled.py", "plants/lanes.py", "sim/loop.py", "gym/kernel.py"}


def test_the_import_graph_matches_what_python_imports():
    """Independent truth for ``dependency_files``: the ballplate modules Python itself loads for
    ``plants.lanes`` (in a fresh interpreter) are a superset of the static closure's modules, and the
    closure misses none that the module's import statements name."""
    import subprocess
    code = ("import sys, ballplate.plants.lanes as m; "
            "print('\\n'.join(sorted(getattr(v, '__file__', '') or '' for k, v in sys.modules.items() "
            "if k.startswith('ballplate'))))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout.split()
    loaded = {str(Path(f).resolve().relative_to(PKG)) for f in out if f}
    static = _rel(jit.dependency_files(PKG / "plants" / "lanes.py"))
    assert static <= loaded


def test_the_stamp_changes_with_a_dependency_and_not_with_an_unrelated_module(tmp_path, monkeypatch):
    tree = tmp_path / "ballplate"
    shutil.copytree(PKG, tree, ignore=shutil.ignore_patterns("__pycache__"))
    monkeypatch.setattr(jit, "PACKAGE", tree)
    for fn in (jit.dependency_files, jit.source_stamp):
        fn.cache_clear()
    try:
        stamp = {m: jit.source_stamp(tree / m) for m in ("plants/compiled.py", "control/pid.py")}
        (tree / "hmi" / "app.py").write_text((tree / "hmi" / "app.py").read_text() + "\n# a docstring edit\n")
        for fn in (jit.dependency_files, jit.source_stamp):
            fn.cache_clear()
        assert {m: jit.source_stamp(tree / m) for m in stamp} == stamp
        f = tree / "models" / "friction.py"
        f.write_text(f.read_text().replace("GAUSS_SEIDEL_SWEEPS = 12", "GAUSS_SEIDEL_SWEEPS = 13"))
        for fn in (jit.dependency_files, jit.source_stamp):
            fn.cache_clear()
        assert jit.source_stamp(tree / "plants/compiled.py") != stamp["plants/compiled.py"]
        assert jit.source_stamp(tree / "control/pid.py") == stamp["control/pid.py"]
    finally:
        for fn in (jit.dependency_files, jit.source_stamp):
            fn.cache_clear()


def test_an_unwritable_cache_folder_falls_back_to_a_temporary_one(tmp_path, monkeypatch):
    blocked = tmp_path / "file-not-folder"
    blocked.write_text("")
    monkeypatch.setenv("NUMBA_CACHE_DIR", str(blocked / "numba"))
    jit.cache_root.cache_clear()
    try:
        root = jit.cache_root()
        assert Path(root).is_dir() and not root.startswith(str(blocked))
    finally:
        jit.cache_root.cache_clear()
    # the scratch folder is the process's: gone when it exits (they piled up in /tmp, one per process)
    r = subprocess.run([sys.executable, "-c", "from ballplate import jit; print(jit.cache_root())"],
                       env=dict(os.environ, NUMBA_CACHE_DIR=str(blocked / "numba")), capture_output=True, text=True)
    scratch = Path(r.stdout.strip())
    assert r.returncode == 0 and scratch.name.startswith("ballplate-numba-") and not scratch.exists()


@pytest.mark.parametrize("module", ["models/eom.py", "plants/compiled.py"])
def test_the_big_physics_is_called_outside_the_lockstep_kernels(module):
    """The generated equations and the substep are inlined only into ``plants.lanes`` (``into_lockstep``):
    inlined everywhere, the first ``simulate`` compiled for minutes."""
    import importlib
    mod = importlib.import_module("ballplate." + module[:-3].replace("/", "."))
    name = "accelerations" if module.endswith("eom.py") else "rk4_substep"
    assert getattr(mod, name).targetoptions["inline"] is jit.into_lockstep


def test_a_cold_first_run_says_it_compiles_and_a_warm_one_does_not(tmp_path):
    """With an empty cache folder the first ``simulate`` names the compile on stderr (once); the second
    run, on the cache the first wrote, says nothing and gives the same numbers."""
    import json
    import os
    import subprocess
    env = {**os.environ, "NUMBA_CACHE_DIR": str(tmp_path / "numba")}
    cmd = [sys.executable, "-m", "ballplate.cli", "simulate", "test1", "--duration", "0.5", "--json"]
    first = subprocess.run(cmd, capture_output=True, text=True, env=env, timeout=600)
    second = subprocess.run(cmd, capture_output=True, text=True, env=env, timeout=600)
    assert first.returncode == 0 and second.returncode == 0, first.stderr + second.stderr
    assert first.stderr.count("ballplate: compiling the simulation kernels, once") == 1
    assert str(tmp_path / "numba") in first.stderr and "compiling" not in second.stderr
    # the same numbers to rounding: a kernel compiled in this process and one loaded from the cache are
    # linked differently (measured: final x 37.48979266031849 against ...850 mm, 3e-16 relative)
    a, b = json.loads(first.stdout)["axes"]["x"], json.loads(second.stdout)["axes"]["x"]
    assert a["final_mm"] == pytest.approx(b["final_mm"], rel=1e-12)
    assert any((tmp_path / "numba").rglob("*.nbi"))            # the index files numba wrote there
    # the same sources installed elsewhere (a wheel beside a checkout): the kernels are found, not rebuilt
    import shutil
    copy = tmp_path / "elsewhere"
    shutil.copytree(jit.PACKAGE, copy / "ballplate", ignore=shutil.ignore_patterns("__pycache__"))
    where = subprocess.run([sys.executable, "-c", "import ballplate; print(ballplate.__file__)"], capture_output=True,
                           text=True, env={**env, "PYTHONPATH": str(copy)}, cwd=tmp_path)
    assert where.stdout.strip() == str(copy / "ballplate" / "__init__.py"), where.stdout   # the copy runs
    third = subprocess.run(cmd, capture_output=True, text=True, timeout=600,
                           env={**env, "PYTHONPATH": str(copy)}, cwd=tmp_path)
    assert third.returncode == 0 and "compiling" not in third.stderr, third.stderr
    assert json.loads(third.stdout)["axes"]["x"]["final_mm"] == pytest.approx(b["final_mm"], rel=1e-12)
