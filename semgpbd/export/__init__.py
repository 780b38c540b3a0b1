"""Export session journals to the formats robotics and biosignal labs already open.

``export_journal(journal, fmt, out=None, force=False, ...)`` writes one journal as

* ``mcap``    — an MCAP file through the Foxglove SDK (well-known Foxglove schemas),
* ``rosbag2`` — a ROS 2 bag directory through ``rosbags`` (storage ``sqlite3`` or ``mcap``),
* ``edf``     — an EDF+ file of the EMG, its envelopes, CC and hand closure, with the
                programming events as annotations (``edfio``),
* ``csv``     — a directory of one CSV file per stream.

Streams, names, units and the clock: docs/export.md. Outputs are written under a temporary
name in the target's directory and renamed into place when complete, so an interrupted
export leaves nothing half-written; an existing output is replaced only with ``force``.
A missing optional package is a :class:`~semgpbd.errors.BackendUnavailableError` naming
``pip install 'semgpbd[export]'``.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

from semgpbd.export.output import atomic_output, default_output
from semgpbd.export.timeline import ExportError, Timeline, load_timeline

__all__ = ["FORMATS", "ROSBAG_STORAGES", "ExportError", "Timeline", "load_timeline", "export_journal",
           "default_output", "export_timeline", "require_packages"]

FORMATS = ("mcap", "rosbag2", "edf", "csv")
ROSBAG_STORAGES = ("sqlite3", "mcap")


_PACKAGES = {"mcap": ("foxglove", "foxglove-sdk"), "rosbag2": ("rosbags.rosbag2", "rosbags"),
             "edf": ("edfio", "edfio"), "csv": None}


def require_packages(fmt: str) -> None:
    """BackendUnavailableError naming ``pip install 'semgpbd[export]'`` when ``fmt``'s writer
    package is missing (checked before any journal is read)."""
    import importlib

    from semgpbd.export.output import missing_extra

    need = _PACKAGES.get(fmt)
    if need is None:
        return
    try:
        importlib.import_module(need[0])
    except ImportError as exc:
        raise missing_extra(need[1], exc) from None


def export_timeline(tl: Timeline, fmt: str, target: Path, *, force: bool = False,
                    rosbag_storage: str = "sqlite3") -> dict[str, Any]:
    """Write ``tl`` as ``fmt`` to ``target`` (atomically); a summary of what was written."""
    if fmt not in FORMATS:
        raise ExportError(f"unknown export format {fmt!r}; one of {', '.join(FORMATS)}")
    if fmt == "rosbag2" and rosbag_storage not in ROSBAG_STORAGES:
        raise ExportError(f"unknown rosbag2 storage {rosbag_storage!r}; one of {', '.join(ROSBAG_STORAGES)}")
    if fmt == "mcap":
        from semgpbd.export.mcap import write_mcap as write
    elif fmt == "rosbag2":
        from semgpbd.export.rosbag2 import write_rosbag2

        def write(t, p):
            return write_rosbag2(t, p, storage=rosbag_storage)
    elif fmt == "edf":
        from semgpbd.export.edf import write_edf as write
    else:
        from semgpbd.export.csv import write_csv as write
    is_dir = fmt in ("rosbag2", "csv")
    with atomic_output(target, is_dir=is_dir, force=force, make_dir=fmt != "rosbag2") as tmp:
        counts = write(tl, tmp)
    return {"journal": str(tl.source), "format": fmt, "path": str(target), "kind": tl.kind,
            "streams": counts, **({"storage": rosbag_storage} if fmt == "rosbag2" else {})}


def export_journal(journal: str | os.PathLike, fmt: str, out: str | os.PathLike | None = None, *,
                   force: bool = False, tau_cc: float = 0.5, emg_section: dict[str, Any] | None = None,
                   rosbag_storage: str = "sqlite3") -> dict[str, Any]:
    """Read ``journal`` and write it as ``fmt`` (to ``out``, default beside the journal)."""
    target = Path(out) if out is not None else default_output(journal, fmt)
    tl = load_timeline(journal, tau_cc=tau_cc, emg_section=emg_section or {})
    return export_timeline(tl, fmt, target, force=force, rosbag_storage=rosbag_storage)
