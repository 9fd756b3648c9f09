"""Output folders that are never left half-written.

``check_out_dir`` refuses, before anything runs, a target that cannot become a folder we can write
(an existing file, ``/proc/...``, a read-only place). ``staged`` gives a temporary folder beside the
target; only when everything was written there are the files moved in (after checking that none of
them would replace a folder), so a failure leaves the target as it was.
"""

from __future__ import annotations

import contextlib
import os
import shutil
import tempfile
from pathlib import Path

from ..errors import InputError


def _existing_ancestor(path: Path) -> Path:
    p = path
    while not p.exists():
        if p.parent == p:
            break
        p = p.parent
    return p


def check_out_dir(path, flag: str = "--out") -> Path:
    """``path`` as a Path if it is (or can become) a writable folder, else an :class:`InputError`."""
    path = Path(path)
    if path.exists() and not path.is_dir():
        raise InputError(f"{flag}: {str(path)!r} exists and is not a folder")
    anc = _existing_ancestor(path.absolute())
    if not anc.is_dir():
        raise InputError(f"{flag}: {str(path)!r} cannot be created: {str(anc)!r} is not a folder")
    try:
        with tempfile.TemporaryFile(dir=anc):
            pass
    except OSError as exc:
        raise InputError(f"{flag}: cannot write in {str(anc)!r}: {exc.strerror or exc}") from None
    return path


@contextlib.contextmanager
def staged(path, flag: str = "--out"):
    """Yield a temporary folder; on success move its files into ``path`` (created if need be)."""
    path = check_out_dir(path, flag)
    anc = _existing_ancestor(path.absolute())
    tmp = Path(tempfile.mkdtemp(prefix=".ballplate-", dir=anc))
    try:
        yield tmp
        names = sorted(p.name for p in tmp.iterdir())
        for n in names:
            if (path / n).is_dir() and not (tmp / n).is_dir():
                raise InputError(f"{flag}: {str(path / n)!r} is a folder; it cannot be replaced by the file {n}")
        try:
            path.mkdir(parents=True, exist_ok=True)
            for n in names:
                dest = path / n
                if (tmp / n).is_dir() and dest.is_dir():
                    shutil.rmtree(dest)
                os.replace(tmp / n, dest)
        except OSError as exc:
            raise InputError(f"{flag}: cannot write {str(path)!r}: {exc.strerror or exc}") from None
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
