"""Atomic file writes: a temp file in the same directory, fsync, then rename.

A crash or kill mid-write leaves the previous file intact (``os.replace`` is atomic on
POSIX and Windows within one filesystem).
"""

from __future__ import annotations

import json
import os
import tempfile
from pathlib import Path
from typing import Any

__all__ = ["write_bytes_atomic", "write_json_atomic"]


def write_bytes_atomic(path: str | os.PathLike, data: bytes) -> Path:
    """Write ``data`` to ``path`` atomically; returns the path."""
    target = Path(path)
    target.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{target.name}.", suffix=".tmp", dir=target.parent)
    try:
        with os.fdopen(fd, "wb") as fh:
            fh.write(data)
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, target)
    except BaseException:
        try:
            os.unlink(tmp)
        except FileNotFoundError:
            pass
        raise
    try:  # make the rename itself durable
        dfd = os.open(target.parent, os.O_RDONLY)
        try:
            os.fsync(dfd)
        finally:
            os.close(dfd)
    except OSError:
        pass
    return target


def write_json_atomic(path: str | os.PathLike, doc: Any) -> Path:
    """Serialise ``doc`` as JSON (NaN refused) and write it atomically."""
    text = json.dumps(doc, indent=2, allow_nan=False, sort_keys=False) + "\n"
    return write_bytes_atomic(path, text.encode("utf-8"))
