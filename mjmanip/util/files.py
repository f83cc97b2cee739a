"""Writing results safely: :func:`atomic_write_text` (a file is replaced whole or not at all) and
:func:`check_output_dir` (an output folder a run can write to, checked before the run starts)."""
from __future__ import annotations

import os
import shutil
import tempfile
from pathlib import Path

__all__ = ["atomic_write_text", "atomic_write_bytes", "check_output_dir", "MIN_FREE_BYTES"]

_UMASK = os.umask(0)
os.umask(_UMASK)  # read once: a replaced file gets the mode a plain open() would give it

#: An output folder with less free space than this is refused before a run starts.
MIN_FREE_BYTES = 50 * 2**20


def atomic_write_text(path: str | Path, text: str) -> Path:
    """Write ``text`` to ``path`` through a temporary file in the same folder, flushed to disk and
    renamed over ``path``: a reader (or a resumed run) sees the old file or the new one, never half."""
    return atomic_write_bytes(path, text.encode("utf-8"))


def atomic_write_bytes(path: str | Path, data: bytes) -> Path:
    """:func:`atomic_write_text` for bytes."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        os.chmod(tmp, 0o666 & ~_UMASK)
        with os.fdopen(fd, "wb") as f:
            f.write(data)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    return path


def check_output_dir(path: str | Path, *, option: str = "--out", min_free: int = MIN_FREE_BYTES) -> Path:
    """Create ``path`` if needed and make sure a run can write there — a file is created and removed,
    and the disk has ``min_free`` bytes free — before the run starts; ``ValueError`` naming ``option``
    and the reason otherwise."""
    path = Path(path)
    try:
        path.mkdir(parents=True, exist_ok=True)
        fd, probe = tempfile.mkstemp(dir=path, prefix=".write-test.")
        os.close(fd)
        os.unlink(probe)
    except OSError as exc:
        raise ValueError(f"{option} {path}: cannot write there ({exc.strerror or exc})") from None
    free = shutil.disk_usage(path).free
    if free < min_free:
        raise ValueError(f"{option} {path}: only {free / 2**20:.1f} MiB free on its disk; a run needs at least "
                         f"{min_free / 2**20:.0f} MiB")
    return path
