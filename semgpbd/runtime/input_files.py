"""Input files checked before they are read: a device node or a FIFO (``/dev/zero``, a
named pipe) given as a program or a calibration would be read forever, so it is refused
up front. A missing file is left to the reader, whose message says how to make one."""

from __future__ import annotations

import os
import stat

from semgpbd.errors import SemgpbdError

__all__ = ["InputFileError", "check_input_file"]


class InputFileError(SemgpbdError):
    """An input path names something that is not a regular file."""


def check_input_file(path: str | os.PathLike, what: str) -> None:
    """InputFileError when ``path`` exists and is not a regular file (``what`` names it)."""
    try:
        st = os.stat(path)
    except FileNotFoundError:
        return
    except OSError as exc:
        raise InputFileError(f"{what} {os.fspath(path)}: {exc.strerror}") from None
    if stat.S_ISDIR(st.st_mode):
        raise InputFileError(f"{what} {os.fspath(path)} is a directory; name the file")
    if not stat.S_ISREG(st.st_mode):
        raise InputFileError(f"{what} {os.fspath(path)} is not a regular file (a device or a pipe)")
