"""Writing output files so that a failure never leaves a half-written file behind.

Every output is written under a temporary name beside it (``.NAME.<pid>.<n>.tmp``) and
renamed into place when complete (`atomic_path`). Inside a `transaction` (each CLI command
runs in one) the renames wait for the end of the command: a command that fails, at its last
figure or its first run, replaces no earlier output. `check_writable` refuses, before any
work, a path that could not be written. A temporary left by a killed process is removed by
the next write of the same name.
"""

from __future__ import annotations

import contextlib
import itertools
import os
import tempfile
from collections.abc import Iterator
from contextvars import ContextVar
from dataclasses import dataclass, field
from pathlib import Path

from dtdc_twin.errors import OutputError

#: Longest file name most file systems take [bytes].
_NAME_MAX = 255
_counter = itertools.count()


@dataclass
class _Transaction:
    renames: list[tuple[Path, Path]] = field(default_factory=list)
    folders: list[Path] = field(default_factory=list)


_active: ContextVar[_Transaction | None] = ContextVar("dtdc_twin_outputs", default=None)


def check_writable(path: str | Path, suffix: str | None, what: str) -> Path:
    """Fail early, before any work, if `path` cannot be an output file of this `suffix`
    (None: a folder): its nearest existing ancestor must be a folder in which a file can be
    created (tried), and the path itself not a folder (or, for a folder, not a file)."""
    path = Path(path)
    if suffix is not None and path.suffix != suffix:
        raise OutputError(f"{what} {path}: must end in {suffix}")
    if suffix is not None and path.is_dir():
        raise OutputError(f"{what} {path}: is a folder (allowed: a {suffix} file)")
    if suffix is None and path.exists() and not path.is_dir():
        raise OutputError(f"{what} {path}: not a folder")
    if suffix is not None and path.exists() and not path.is_file():
        raise OutputError(f"{what} {path}: not a regular file")
    if len(os.fsencode(_temporary_name(path.name))) > _NAME_MAX:
        raise OutputError(f"{what} {path}: file name too long (allowed: at most "
                          f"{_NAME_MAX - 30} bytes)")
    ancestor = path if suffix is None else path.parent
    while not ancestor.exists() and ancestor != ancestor.parent:
        ancestor = ancestor.parent
    if not ancestor.is_dir():
        raise OutputError(f"{what} {path}: {ancestor} is not a folder")
    try:
        fd, probe = tempfile.mkstemp(dir=ancestor, prefix=".dtdc-twin-probe-")
        os.close(fd)
        os.unlink(probe)
    except OSError as exc:
        raise OutputError(f"{what} {path}: cannot write in {ancestor} "
                          f"({exc.strerror or exc})") from None
    return path


@contextlib.contextmanager
def transaction() -> Iterator[None]:
    """Outputs written inside the block (by `atomic_path`) are renamed into place together
    when it succeeds; if it raises, none is, their temporaries are deleted and the folders
    made for them removed (if still empty)."""
    pending = _Transaction()
    token = _active.set(pending)
    try:
        yield
        for tmp, final in pending.renames:
            try:
                os.replace(tmp, final)
            except OSError as exc:
                raise OutputError(f"{final}: cannot write ({exc.strerror or exc})") from None
        pending.folders.clear()
    finally:
        _active.reset(token)
        for tmp, _ in pending.renames:
            with contextlib.suppress(FileNotFoundError):
                tmp.unlink()
        for folder in reversed(pending.folders):
            with contextlib.suppress(OSError):
                folder.rmdir()


@contextlib.contextmanager
def outside_transaction() -> Iterator[None]:
    """Outputs written inside the block are renamed into place at once, whatever the
    enclosing `transaction` (a sweep's per-run recordings, kept with its finished rows)."""
    token = _active.set(None)
    try:
        yield
    finally:
        _active.reset(token)


@contextlib.contextmanager
def atomic_path(path: str | Path, immediate: bool = False) -> Iterator[Path]:
    """Yield a temporary path beside `path`; rename it to `path` if the block succeeds (at
    the end of the enclosing `transaction`, unless `immediate`), delete it otherwise. An
    earlier file at `path` survives any failure."""
    final = Path(path)
    pending = None if immediate else _active.get()
    tmp = final.with_name(_temporary_name(final.name))
    kept = False
    try:
        _make_folder(final.parent, pending)
        remove_stale_temporaries(final)
        yield tmp
        if pending is None:
            os.replace(tmp, final)
        else:
            pending.renames.append((tmp, final))
            kept = True
    except OSError as exc:
        raise OutputError(f"{final}: cannot write ({exc.strerror or exc})") from None
    finally:
        if not kept:
            with contextlib.suppress(FileNotFoundError, NotADirectoryError):
                tmp.unlink()


def remove_stale_temporaries(final: Path) -> None:
    """Delete the temporaries of `final` that processes no longer running left behind."""
    prefix = f".{final.name}."
    try:
        names = os.listdir(final.parent)
    except OSError:
        return
    for name in names:
        if not (name.startswith(prefix) and name.endswith(".tmp")):
            continue
        pid = name[len(prefix):-len(".tmp")].split(".")[0]
        if pid.isdigit() and not process_alive(int(pid)):
            with contextlib.suppress(OSError):
                (final.parent / name).unlink()


def _temporary_name(name: str) -> str:
    return f".{name}.{os.getpid()}.{next(_counter)}.tmp"


def process_alive(pid: int) -> bool:
    """Whether process `pid` exists (this process always does)."""
    if pid == os.getpid():
        return True
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


def _make_folder(folder: Path, pending: _Transaction | None) -> None:
    """Create `folder` and its missing parents, noting them in the transaction."""
    missing = []
    while not folder.exists() and folder != folder.parent:
        missing.append(folder)
        folder = folder.parent
    for made in reversed(missing):
        made.mkdir(exist_ok=True)
        if pending is not None:
            pending.folders.append(made)
