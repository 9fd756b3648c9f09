"""How ballplate's numba kernels are compiled and cached: one fast-math set, one cache policy.

Every module with ``@nb.njit`` code imports this one before it decorates anything, which installs
:class:`SourceTreeLocator` at the head of numba's cache locators (once per process).

Why a locator of our own: numba invalidates a cached kernel only when *its own* source file changes,
not when a function it calls (inlined, from another module) does, so after an edit of the friction law
a stale loop would run the old physics. Keying the whole cache by every source file (what ballplate did
before) is safe but recompiles every kernel (minutes) after a docstring edit in the HMI. Here a
kernel's freshness stamp is the hash of its module's source *and of every ballplate module it imports,
transitively* (read from the import statements): editing ``hmi/app.py`` recompiles nothing; editing
``models/friction.py`` recompiles the kernels of the modules that import it, directly or not (the
plants, the loops, the Gymnasium kernel), and not the controllers'.

The cache lives in ``$NUMBA_CACHE_DIR`` when the user sets it, else ``$XDG_CACHE_HOME/ballplate/numba``
(``~/.cache/ballplate/numba``); when neither can be written, in a fresh temporary folder (the kernels
then compile in every process, and nothing fails). Inside it a module's kernels sit under the module's
path in the package (``ballplate/plants/``), whatever folder the package was installed in: a wheel
installed beside a checkout of the same sources loads the kernels the checkout compiled.
"""

from __future__ import annotations

import ast
import atexit
import functools
import hashlib
import os
import shutil
import tempfile
from pathlib import Path

from numba.core import caching

#: fast-math flags of the physics and the controllers: contraction and reassociation, keeping NaN and
#: Inf meaningful (a diverged run must read as NaN, not be optimised away)
FAST = {"contract", "afn", "reassoc", "nsz", "arcp"}

#: the modules whose kernels are loops over lockstep lanes (``plants.lanes``): LLVM vectorises such a
#: loop only when every call in its body is inlined
LOCKSTEP_MODULES = frozenset({"ballplate.plants.lanes"})


def into_lockstep(expr, caller_ir, callee_ir) -> bool:
    """numba's inline cost model (``inline=into_lockstep``) for the physics' big functions: inlined
    into the lockstep kernels (:data:`LOCKSTEP_MODULES`), called everywhere else.

    Called, a function is compiled once and linked wherever it is used; inlined at numba's level, it is
    typed and lowered again at every call site, and a 250-line generated equation inlined through
    three layers made the first run compile for minutes (measured: ``simulate test1`` cold, 156 s
    with everything inlined, 25 s with the physics called). numba asks this for every call site of
    the function being compiled, nested ones included, with ``caller_ir`` that function's IR.
    """
    return getattr(caller_ir.func_id.func, "__module__", None) in LOCKSTEP_MODULES

PACKAGE = Path(__file__).resolve().parent


def _module_file(name: str) -> Path | None:
    """The file of ballplate module ``name`` (dotted, ``ballplate.x.y``), or None."""
    parts = name.split(".")
    if parts[0] != PACKAGE.name:
        return None
    base = PACKAGE.joinpath(*parts[1:])
    for f in (base.with_suffix(".py"), base / "__init__.py"):
        if f.is_file():
            return f
    return None


def _imports(path: Path) -> set[Path]:
    """The ballplate modules ``path`` imports (anywhere in it, lazily or not): ``from .x import y`` names
    module ``x.y`` when that is a module, else ``x`` itself."""
    try:
        rel = path.relative_to(PACKAGE).with_suffix("").parts
        package: list[str] | None = [PACKAGE.name, *rel[:-1]]   # the package a relative import starts from
    except ValueError:
        package = None                        # a plug-in outside the package: its absolute imports only
    out: set[Path] = set()
    for node in ast.walk(ast.parse(path.read_bytes())):
        if isinstance(node, ast.Import):
            names = [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            if node.level and package is None:
                continue
            if node.level and package is not None:
                base = package[: len(package) - node.level + 1]
                stem = ".".join(base + ([node.module] if node.module else []))
            else:
                stem = node.module or ""
            names = []
            for a in node.names:
                names.append(f"{stem}.{a.name}" if _module_file(f"{stem}.{a.name}") else stem)
        else:
            continue
        out.update(f for f in map(_module_file, names) if f is not None)
    return out


#: sources a module's kernels depend on beyond its imports: ``control.law``'s plug-in laws
_EXTRA: dict[Path, tuple[Path, ...]] = {}


def depend_on(module: Path, files) -> None:
    """Make every kernel that imports ``module`` (transitively) depend on ``files`` too: ``control.law``
    names its plug-in laws' modules here, before any kernel is looked up in the cache."""
    _EXTRA[module] = tuple(files)
    dependency_files.cache_clear()
    source_stamp.cache_clear()


@functools.lru_cache(maxsize=None)
def dependency_files(path: Path) -> tuple[Path, ...]:
    """``path`` and every ballplate module it imports, transitively (and what :func:`depend_on`
    added), sorted."""
    seen: set[Path] = set()
    todo = [path]
    while todo:
        f = todo.pop()
        if f not in seen:
            seen.add(f)
            todo.extend(_imports(f))
            todo.extend(_EXTRA.get(f, ()))
    return tuple(sorted(seen))


@functools.lru_cache(maxsize=None)
def source_stamp(path: Path) -> str:
    """The hash of ``path``'s source and its dependencies' (:func:`dependency_files`)."""
    h = hashlib.sha256()
    for f in dependency_files(path):
        name = str(f.relative_to(PACKAGE)) if f.is_relative_to(PACKAGE) else str(f)
        h.update(name.encode() + b"\0" + f.read_bytes() + b"\0")
    return h.hexdigest()


def _writable(folder: str) -> bool:
    try:
        os.makedirs(folder, exist_ok=True)
        tempfile.TemporaryFile(dir=folder).close()
    except OSError:
        return False
    return True


@functools.lru_cache(maxsize=None)
def cache_root() -> str:
    """The folder the kernels are cached in (see the module's docstring for the choice)."""
    chosen = os.environ.get("NUMBA_CACHE_DIR")
    if not chosen:
        base = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
        chosen = os.path.join(base, "ballplate", "numba")
    if _writable(chosen):
        return chosen
    # the process's own, removed when it exits (it helps no later process: they would compile anyway)
    scratch = tempfile.mkdtemp(prefix="ballplate-numba-")
    atexit.register(shutil.rmtree, scratch, ignore_errors=True)
    return scratch


class SourceTreeLocator(caching._CacheLocator):
    """numba's cache locator for ballplate's kernels: stamped by their dependencies' sources."""

    def __init__(self, py_func, py_file: Path):
        self._py_file = py_file
        self._lineno = py_func.__code__.co_firstlineno
        # the folder is named by the module's place in the package, not by where the package is installed:
        # an editable checkout and an installed wheel of the same sources share their kernels (each
        # entry is stamped by the sources' content, so a different version never runs stale code; it
        # recompiles and takes the entry over)
        self._cache_path = os.path.join(cache_root(), PACKAGE.name, *py_file.relative_to(PACKAGE).parent.parts)

    def get_cache_path(self) -> str:
        return self._cache_path

    def get_source_stamp(self) -> str:
        return source_stamp(self._py_file)

    def get_disambiguator(self) -> str:
        return str(self._lineno)

    @classmethod
    def from_function(cls, py_func, py_file):
        try:
            path = Path(py_file).resolve()
            path.relative_to(PACKAGE)
        except (ValueError, OSError):
            return None          # not ours: numba's own locators decide
        if not path.is_file():
            return None
        self = cls(py_func, path)
        try:
            self.ensure_cache_path()
        except OSError:
            return None
        return self


def cached(kernel) -> bool:
    """Whether ``kernel`` (a ``cache=True`` dispatcher) has a fresh entry in the cache: its index is
    there and stamped with today's sources. True when that cannot be told (nothing is announced)."""
    index = getattr(getattr(kernel, "_cache", None), "_cache_file", None)
    if index is None:
        return True
    try:
        return bool(index._load_index())
    except Exception:  # noqa: BLE001 - an unreadable index: numba recompiles, we just say nothing
        return True


def announce_compile(kernels, what: str, about: str) -> bool:
    """Note, before a long first compile, what is compiling and roughly for how long, when any of
    ``kernels`` is not cached (after an install, an upgrade or an edit of what they use): one INFO
    record of the ``ballplate`` logger (the CLI prints it on stderr). Returns whether it did."""
    if all(cached(k) for k in kernels):
        return False
    import logging
    logging.getLogger("ballplate").info(f"compiling {what}, once (about {about} on 2 cores; cached in "
                                        f"{cache_root()} for the next runs)")
    return True


def _install() -> None:
    impl = getattr(caching, "CacheImpl", None) or getattr(caching, "_CacheImpl")   # named _CacheImpl before numba 0.61
    classes = impl._locator_classes
    if SourceTreeLocator not in classes:
        classes.insert(0, SourceTreeLocator)


_install()
