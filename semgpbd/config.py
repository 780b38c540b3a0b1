"""TOML configuration with profiles, validated against the embedded default.

Lookup order for the file: the ``path`` argument (``--config``), ``$SEMGPBD_CONFIG``,
``./semgpbd.toml``; none means the embedded default (every device simulated). The file is
merged over the default, then ``[profiles.NAME]`` (``--profile`` / ``$SEMGPBD_PROFILE``) over
that. Every key must exist in the default (except device roles, which are free names, and
backend ``options``, which the backend's constructor validates when the device is opened).
Unknown keys and wrong types raise :class:`ConfigError` naming the key, the file and the
nearest valid key.
"""

from __future__ import annotations

import copy
import difflib
import inspect
import os
import tomllib
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from typing import Any

from semgpbd.errors import ConfigError

__all__ = ["Config", "load_config", "default_config", "check_options"]

_DEVICE_KEYS = {"backend": str, "kind": str, "options": dict}


def _default_data() -> dict[str, Any]:
    text = resources.files("semgpbd").joinpath("default_config.toml").read_text(encoding="utf-8")
    return tomllib.loads(text)


def _nearest(key: str, valid: list[str]) -> str | None:
    m = difflib.get_close_matches(key, valid, n=1, cutoff=0.5)
    return m[0] if m else None


def _where(path: str | None) -> str:
    return path or "<embedded default>"


def _type_name(t: type) -> str:
    return {str: "string", int: "integer", float: "number", bool: "boolean", dict: "table",
            list: "array"}.get(t, t.__name__)


def _type_ok(value: Any, expected: type) -> bool:
    if expected is float:
        return isinstance(value, (int, float)) and not isinstance(value, bool)
    if expected is int:
        return isinstance(value, int) and not isinstance(value, bool)
    return isinstance(value, expected)


def _unknown(key: str, valid: list[str], path: str | None) -> ConfigError:
    near = _nearest(key.rsplit(".", 1)[-1], [v.rsplit(".", 1)[-1] for v in valid])
    hint = f"; did you mean '{key.rsplit('.', 1)[0] + '.' if '.' in key else ''}{near}'?" if near else ""
    return ConfigError(f"unknown config key '{key}' in {_where(path)}{hint} "
                       f"(valid here: {', '.join(sorted(v.rsplit('.', 1)[-1] for v in valid))})",
                       key=key, path=path,
                       suggestion=(key.rsplit(".", 1)[0] + "." + near if "." in key else near) if near else None)


def _validate(data: dict, schema: dict, prefix: str, path: str | None) -> None:
    for key, value in data.items():
        dotted = f"{prefix}{key}"
        if prefix == "" and key == "profiles":
            continue
        if prefix == "" and key == "devices":
            if not isinstance(value, dict):
                raise ConfigError(f"'devices' in {_where(path)} must be a table", key="devices", path=path)
            for role, entry in value.items():
                _validate_device(f"devices.{role}", entry, path)
            continue
        if key not in schema:
            raise _unknown(dotted, [f"{prefix}{k}" for k in schema], path)
        expected = schema[key]
        if isinstance(expected, dict):
            if not isinstance(value, dict):
                raise ConfigError(f"config key '{dotted}' in {_where(path)} must be a table, "
                                  f"got {value!r}", key=dotted, path=path)
            _validate(value, expected, dotted + ".", path)
        elif not _type_ok(value, type(expected)):
            raise ConfigError(f"config key '{dotted}' in {_where(path)} must be a "
                              f"{_type_name(type(expected))} (like {expected!r}), got {value!r}",
                              key=dotted, path=path)


def _validate_device(prefix: str, entry: Any, path: str | None) -> None:
    if not isinstance(entry, dict):
        raise ConfigError(f"'{prefix}' in {_where(path)} must be a table with backend = \"...\"",
                          key=prefix, path=path)
    for key, value in entry.items():
        if key not in _DEVICE_KEYS:
            raise _unknown(f"{prefix}.{key}", [f"{prefix}.{k}" for k in _DEVICE_KEYS], path)
        if not _type_ok(value, _DEVICE_KEYS[key]):
            raise ConfigError(f"config key '{prefix}.{key}' in {_where(path)} must be a "
                              f"{_type_name(_DEVICE_KEYS[key])}, got {value!r}",
                              key=f"{prefix}.{key}", path=path)


def _merge(base: dict, over: dict) -> dict:
    out = copy.deepcopy(base)
    for key, value in over.items():
        if key == "devices" and isinstance(value, dict):
            devices = out.setdefault("devices", {})
            for role, entry in value.items():
                old = devices.get(role)
                if old is None or entry.get("backend", old.get("backend")) != old.get("backend"):
                    devices[role] = copy.deepcopy(entry)  # a new backend drops the old options
                else:
                    devices[role] = _merge(old, entry)
        elif isinstance(value, dict) and isinstance(out.get(key), dict):
            out[key] = _merge(out[key], value)
        else:
            out[key] = copy.deepcopy(value)
    return out


@dataclass(frozen=True)
class Config:
    """A validated configuration. ``data`` is the merged tree; read it with :meth:`get`."""

    data: dict[str, Any]
    path: str | None = None
    profile: str | None = None
    profiles: tuple[str, ...] = field(default_factory=tuple)

    def get(self, dotted: str) -> Any:
        """Value at ``a.b.c``; ConfigError naming the nearest key when absent."""
        node: Any = self.data
        walked = []
        for part in dotted.split("."):
            if not isinstance(node, dict) or part not in node:
                valid = [".".join(walked + [k]) for k in node] if isinstance(node, dict) else []
                raise _unknown(dotted, valid, self.path)
            node = node[part]
            walked.append(part)
        return copy.deepcopy(node)

    def section(self, name: str) -> dict[str, Any]:
        return self.get(name)

    def device(self, role: str) -> tuple[str, str, dict[str, Any]]:
        """(kind, backend name, options) of the device role (``emg``, ``gripper``, ...)."""
        devices = self.data.get("devices", {})
        if role not in devices:
            raise _unknown(f"devices.{role}", [f"devices.{r}" for r in devices], self.path)
        entry = devices[role]
        if "backend" not in entry:
            raise ConfigError(f"'devices.{role}' in {_where(self.path)} has no backend = \"...\"",
                              key=f"devices.{role}.backend", path=self.path)
        return entry.get("kind", role), entry["backend"], dict(entry.get("options", {}))

    def roles(self) -> list[str]:
        return sorted(self.data.get("devices", {}))

    def with_overrides(self, overrides: dict[str, Any]) -> "Config":
        """A copy with ``overrides`` (a nested dict like the file) merged and validated."""
        _validate(overrides, _SCHEMA, "", "<overrides>")
        return Config(_merge(self.data, overrides), self.path, self.profile, self.profiles)


_SCHEMA = {k: v for k, v in _default_data().items() if k != "devices"}


def default_config() -> Config:
    """The embedded default (every device simulated)."""
    return Config(_default_data(), None, None, ())


def load_config(path: str | os.PathLike | None = None, profile: str | None = None) -> Config:
    """Find, parse, validate and merge the configuration (see the module docstring)."""
    if path is None:
        path = os.environ.get("SEMGPBD_CONFIG") or None
        if path is None and Path("semgpbd.toml").is_file():
            path = "semgpbd.toml"
    if profile is None:
        profile = os.environ.get("SEMGPBD_PROFILE") or None
    base = _default_data()
    file_data: dict[str, Any] = {}
    spath = None if path is None else str(path)
    if spath is not None:
        try:
            with open(spath, "rb") as fh:
                file_data = tomllib.load(fh)
        except FileNotFoundError:
            raise ConfigError(f"config file {spath} does not exist; pass an existing file to "
                              "--config or unset $SEMGPBD_CONFIG", path=spath) from None
        except tomllib.TOMLDecodeError as exc:
            raise ConfigError(f"config file {spath} is not valid TOML: {exc}", path=spath) from None
        except OSError as exc:
            raise ConfigError(f"cannot read config file {spath}: {exc}", path=spath) from None
    _validate(file_data, _SCHEMA, "", spath)
    profiles = file_data.get("profiles", {})
    if not isinstance(profiles, dict):
        raise ConfigError(f"'profiles' in {_where(spath)} must be a table of tables",
                          key="profiles", path=spath)
    for name, table in profiles.items():
        if not isinstance(table, dict):
            raise ConfigError(f"'profiles.{name}' in {_where(spath)} must be a table",
                              key=f"profiles.{name}", path=spath)
        if "profiles" in table:
            raise ConfigError(f"profiles cannot nest ('profiles.{name}.profiles' in {_where(spath)})",
                              key=f"profiles.{name}.profiles", path=spath)
        _validate(table, _SCHEMA, "", spath)
    merged = _merge(base, {k: v for k, v in file_data.items() if k != "profiles"})
    if profile is not None:
        if profile not in profiles:
            near = _nearest(profile, list(profiles))
            hint = f"; did you mean '{near}'?" if near else ""
            raise ConfigError(f"profile '{profile}' is not defined in {_where(spath)}{hint} "
                              f"(defined: {', '.join(sorted(profiles)) or 'none'})",
                              key=f"profiles.{profile}", path=spath, suggestion=near)
        merged = _merge(merged, profiles[profile])
    return Config(merged, spath, profile, tuple(sorted(profiles)))


def check_options(cls: type, options: dict[str, Any], where: str, path: str | None) -> None:
    """Check backend ``options`` against ``cls.__init__``'s keyword parameters and defaults."""
    try:
        sig = inspect.signature(cls.__init__)
    except (TypeError, ValueError):  # pragma: no cover - builtins
        return
    params = {n: p for n, p in sig.parameters.items()
              if n != "self" and p.kind in (p.KEYWORD_ONLY, p.POSITIONAL_OR_KEYWORD)}
    if any(p.kind is p.VAR_KEYWORD for p in sig.parameters.values()):
        return
    valid = [n for n in params if n != "clock"]
    for key, value in options.items():
        if key not in valid:
            raise _unknown(f"{where}.{key}", [f"{where}.{v}" for v in valid], path)
        default = params[key].default
        if default is not inspect.Parameter.empty and default is not None \
                and not _type_ok(value, type(default)):
            raise ConfigError(f"config key '{where}.{key}' in {_where(path)} must be a "
                              f"{_type_name(type(default))} (like {default!r}), got {value!r}",
                              key=f"{where}.{key}", path=path)
