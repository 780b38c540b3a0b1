"""Output locations checked before a command starts its work (issue 12 item 9).

A command that writes a file (``--out``, ``--journal``) or a directory of files (``demo``/
``report`` ``--out``) checks the location first, so an operator never runs a calibration or
a whole demonstration only to lose it on an unwritable path. A file's parent must be an
existing, writable directory and the file must not be a directory; a directory output may
be created (with its missing parents) but its nearest existing ancestor must be a writable
directory. Writability is probed by creating and removing a uniquely named empty file
(``os.access`` says yes to root on ``/proc``), so nothing is left behind.
"""

from __future__ import annotations

import os
import secrets
from pathlib import Path

from semgpbd.errors import SemgpbdError

__all__ = ["OutputPathError", "check_output_file", "check_output_dir"]


class OutputPathError(SemgpbdError):
    """An output location cannot be written (checked before any work starts)."""


def _probe(directory: Path) -> str | None:
    """None when a file can be created in ``directory``, else why not."""
    probe = directory / f".semgpbd-write-probe-{secrets.token_hex(6)}"
    try:
        fd = os.open(probe, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o600)
    except OSError as exc:
        return exc.strerror or type(exc).__name__
    os.close(fd)
    try:
        os.unlink(probe)
    except OSError:  # pragma: no cover - created but not removable: still writable
        pass
    return None


def check_output_file(path: str | os.PathLike, option: str) -> Path:
    """``path`` as a Path when a file can be written there; OutputPathError naming the
    option and the reason otherwise."""
    p = Path(path)
    if str(path) == "" or p.name in ("", ".", ".."):
        raise OutputPathError(f"{option} {str(path)!r} is not a file name")
    if p.is_dir():
        raise OutputPathError(f"{option} {p} is a directory; name a file (e.g. {p / 'out.json'})")
    parent = p.parent if str(p.parent) else Path(".")
    if not parent.exists():
        raise OutputPathError(f"{option} {p}: the directory {parent} does not exist; create it first")
    if not parent.is_dir():
        raise OutputPathError(f"{option} {p}: {parent} is not a directory")
    if p.exists() and not os.access(p, os.W_OK):
        raise OutputPathError(f"{option} {p} exists and is not writable")
    why = _probe(parent)
    if why is not None:
        raise OutputPathError(f"{option} {p}: cannot write in {parent} ({why})")
    return p


def check_output_dir(path: str | os.PathLike, option: str) -> Path:
    """``path`` as a Path when it is (or can be made) a writable directory."""
    p = Path(path)
    if str(path) == "":
        raise OutputPathError(f"{option} '' is not a directory name")
    if p.exists() and not p.is_dir():
        raise OutputPathError(f"{option} {p} exists and is not a directory")
    anc = p
    while not anc.exists():
        if anc.parent == anc:
            break
        anc = anc.parent
    if anc.exists() and not anc.is_dir():
        raise OutputPathError(f"{option} {p}: {anc} is a file, not a directory")
    why = _probe(anc)
    if why is not None:
        raise OutputPathError(f"{option} {p}: cannot write in {anc} ({why})")
    return p
