"""Writing output files so that a failure never leaves a half-written file behind."""

from __future__ import annotations

import contextlib
import os
from collections.abc import Iterator
from pathlib import Path

from dtdc_twin.errors import OutputError


def check_writable(path: str | Path, suffix: str, what: str) -> Path:
    """Fail early, before any work, if `path` cannot be an output file of this `suffix`."""
    path = Path(path)
    if path.suffix != suffix:
        raise OutputError(f"{what} {path}: must end in {suffix}")
    parent = path.parent
    while not parent.exists():
        parent = parent.parent
    if not os.access(parent, os.W_OK) or path.is_dir():
        raise OutputError(f"{what} {path}: not writable")
    return path


@contextlib.contextmanager
def atomic_path(path: str | Path) -> Iterator[Path]:
    """Yield a temporary path beside `path`; rename it to `path` if the block succeeds,
    delete it otherwise. An earlier file at `path` survives any failure."""
    final = Path(path)
    tmp = final.with_name(f".{final.name}.{os.getpid()}.tmp")
    try:
        final.parent.mkdir(parents=True, exist_ok=True)
        yield tmp
        os.replace(tmp, final)
    except OSError as exc:
        raise OutputError(f"{final}: cannot write ({exc.strerror or exc})") from None
    finally:
        with contextlib.suppress(FileNotFoundError):
            tmp.unlink()
