"""pluggy hook specifications of semgpbd (project name ``"semgpbd"``).

A plugin is a module (or object) with functions marked ``@semgpbd.hookimpl``. Bundled
plugins are declared under the entry-point group ``semgpbd`` in ``pyproject.toml`` exactly
like third-party ones; ``SEMGPBD_DISABLE_PLUGINS=1`` switches entry-point loading off (or a
comma-separated list of plugin names switches those off; ``0``/``false``/empty loads all).

A hookimpl may take fewer arguments than its spec (``registry`` is the only one here), as
pluggy allows; the registry records each backend under the registering plugin's name.
"""

from __future__ import annotations

import pluggy

PROJECT = "semgpbd"

hookspec = pluggy.HookspecMarker(PROJECT)
hookimpl = pluggy.HookimplMarker(PROJECT)


@hookspec
def semgpbd_register_backends(registry) -> None:  # type: ignore[empty-body]
    """Register device backends: call ``registry.add(kind, name, "module:Class", ...)``.

    Keep the target a string so heavy optional packages (bleak, pybullet, python-can) are
    imported only when that backend is opened.

    .. versionadded:: 0.1
    """
