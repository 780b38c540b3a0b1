"""Silence liblsl's INFO lines for ``semgpbd -q`` (issue 12 item 11).

liblsl logs to stderr at INFO level by default ("Loaded default config", its git hash, ...).
Its verbosity is the ``level`` key of the ``[log]`` section of its INI config (-2 errors
only ... 9 most detail); the config comes from ``$LSLAPICFG``, ``./lsl_api.cfg``,
``~/lsl_api/lsl_api.cfg`` or ``/etc/lsl_api/lsl_api.cfg`` (first found), or, taking
precedence over every file, from ``pylsl.set_config_content`` (pylsl >= 1.17, liblsl
>= 1.17.7), which must be called before liblsl's first use. :func:`quiet_liblsl` reads the
operator's own config file (so multicast / port settings stay), sets ``[log] level = -2``
and hands the result to liblsl. Sources: liblsl ``api_config.cpp``, the pylsl docstring
of ``set_config_content``; see docs/configuration.md.
"""

from __future__ import annotations

import configparser
import importlib.util
import io
import os
from pathlib import Path

__all__ = ["ERRORS_ONLY", "quiet_liblsl", "liblsl_config_file"]

#: liblsl's log level for errors only
ERRORS_ONLY = -2


def liblsl_config_file() -> Path | None:
    """The config file liblsl would read, in its own lookup order."""
    env = os.environ.get("LSLAPICFG")
    candidates = [Path(env)] if env else []
    candidates += [Path("lsl_api.cfg"), Path.home() / "lsl_api" / "lsl_api.cfg",
                   Path("/etc/lsl_api/lsl_api.cfg")]
    for c in candidates:
        if c.is_file():
            return c
    return None


def quiet_config_text(existing: str | None) -> str | None:
    """``existing`` (liblsl INI text, or None) with ``[log] level = -2``; None when it cannot
    be parsed (then it is left to liblsl as it is)."""
    parser = configparser.ConfigParser(interpolation=None, strict=False)
    parser.optionxform = str  # liblsl's keys are case-sensitive
    try:
        if existing:
            parser.read_string(existing)
    except configparser.Error:
        return None
    if not parser.has_section("log"):
        parser.add_section("log")
    parser.set("log", "level", str(ERRORS_ONLY))
    buf = io.StringIO()
    parser.write(buf)
    return buf.getvalue()


def quiet_liblsl() -> bool:
    """Ask liblsl to log errors only; False when pylsl is absent or cannot take it."""
    if importlib.util.find_spec("pylsl") is None:
        return False
    try:
        import pylsl
    except Exception:  # pylsl present but its liblsl is not: nothing will log  # noqa: BLE001
        return False
    path = liblsl_config_file()
    try:
        existing = path.read_text(encoding="utf-8") if path is not None else None
    except (OSError, UnicodeDecodeError):
        return False
    text = quiet_config_text(existing)
    if text is None:
        return False
    try:
        pylsl.set_config_content(text)
    except (NotImplementedError, AttributeError):  # liblsl < 1.17.7
        return False
    return True
