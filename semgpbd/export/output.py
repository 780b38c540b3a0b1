"""Where an export goes and how it gets there atomically.

A file is written to a temporary name in the target's directory and renamed over the
target; a directory output (a rosbag2 bag, the CSV set) is built inside a temporary
directory beside the target and renamed into place. An existing target is refused unless
``force``; with ``force`` it is replaced only once the new output is complete.
"""

from __future__ import annotations

import contextlib
import os
import shutil
import tempfile
from pathlib import Path
from typing import Iterator

from semgpbd.export.timeline import ExportError
from semgpbd.runtime.output_paths import check_output_file

__all__ = ["default_output", "check_target", "atomic_output", "missing_extra"]

_SUFFIX = {"mcap": ".mcap", "rosbag2": ".rosbag2", "edf": ".edf", "csv": ".csv.d"}


def default_output(journal: str | os.PathLike, fmt: str) -> Path:
    """Beside the journal, its name with ``.journal`` replaced by the format's extension:
    ``p.teach.journal`` -> ``p.teach.mcap`` / ``p.teach.rosbag2/`` / ``p.teach.edf`` /
    ``p.teach.csv.d/``."""
    p = Path(journal)
    stem = p.name[: -len(".journal")] if p.name.endswith(".journal") else p.name
    return p.with_name(stem + _SUFFIX[fmt])


def check_target(target: Path, *, force: bool, option: str = "--out") -> Path:
    """Refuse an output that exists (unless ``force``) or cannot be written, before any work."""
    if target.exists() or target.is_symlink():
        if not force:
            raise ExportError(f"{option} {target} already exists; use --force to replace it")
    else:
        check_output_file(target, option)
    parent = target.parent if str(target.parent) else Path(".")
    check_output_file(parent / f".{target.name}.probe", option)  # the parent is writable
    return target


def missing_extra(package: str, exc: ImportError):
    from semgpbd.errors import BackendUnavailableError

    return BackendUnavailableError(
        f"exporting needs the Python package {package!r}, which is not installed ({exc}); "
        "install it with: pip install 'semgpbd[export]'", package=package)


@contextlib.contextmanager
def atomic_output(target: Path, *, is_dir: bool, force: bool, make_dir: bool = True) -> Iterator[Path]:
    """Yield a temporary path to write (for a directory output, created unless ``make_dir`` is
    False: the writer makes it); on success it replaces ``target``."""
    target = Path(target)
    check_target(target, force=force)
    parent = target.parent if str(target.parent) else Path(".")
    holder = Path(tempfile.mkdtemp(prefix=f".{target.name}.", suffix=".tmp", dir=parent))
    tmp = holder / target.name
    try:
        if is_dir and make_dir:
            tmp.mkdir()
        yield tmp
        if not (tmp.exists()):
            raise ExportError(f"the {target.name} writer produced nothing")
        old = None
        if target.exists() or target.is_symlink():
            if target.is_dir() and not target.is_symlink():
                old = holder / (target.name + ".old")
                os.rename(target, old)
            elif is_dir:
                os.unlink(target)
        if not is_dir:
            os.chmod(tmp, 0o644)
        os.replace(tmp, target)
        with contextlib.suppress(OSError):
            dfd = os.open(parent, os.O_RDONLY)
            try:
                os.fsync(dfd)
            finally:
                os.close(dfd)
    finally:
        shutil.rmtree(holder, ignore_errors=True)
