"""Crash-safe file writes: a file is either its old version or its complete new one, never a partial write.

The content goes to a temporary file in the destination's folder, is flushed and fsync'ed, then
``os.replace``-d over the destination (atomic on POSIX and Windows within one file system). A process killed
mid-write leaves at most a ``.<name>.tmp-*`` file behind, which readers never look at.
"""

from __future__ import annotations

import contextlib
import json
import os
import tempfile
from collections.abc import Iterator
from typing import Any


@contextlib.contextmanager
def atomic_path(path: str | os.PathLike) -> Iterator[str]:
    """Yield a temporary path beside ``path`` to write to; on success it replaces ``path``, on error it is removed."""
    path = os.fspath(path)
    folder = os.path.dirname(os.path.abspath(path))
    os.makedirs(folder, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{os.path.basename(path)}.tmp-", dir=folder)
    os.close(fd)
    os.chmod(tmp, 0o666 & ~_umask())  # mkstemp makes 0600 files; give the file the mode open() would
    try:
        yield tmp
        with open(tmp, "rb+") as f:
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(FileNotFoundError):
            os.remove(tmp)
        raise


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def write_text(path: str | os.PathLike, text: str) -> None:
    """Write ``text`` (UTF-8) to ``path`` atomically."""
    with atomic_path(path) as tmp, open(tmp, "w", encoding="utf-8", newline="") as f:
        f.write(text)


def write_json(path: str | os.PathLike, data: Any, **kwargs) -> None:
    """``json.dump`` to ``path`` atomically (indent 2 and a final newline unless ``kwargs`` say otherwise)."""
    kwargs.setdefault("indent", 2)
    write_text(path, json.dumps(data, **kwargs) + "\n")


__all__ = ["atomic_path", "write_json", "write_text"]
