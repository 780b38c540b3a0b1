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
import stat
import tomllib
import types
import typing
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from typing import Any

from semgpbd import config_schema
from semgpbd.errors import ConfigError
from semgpbd.registry import KINDS

__all__ = ["Config", "load_config", "default_config", "check_options"]

_DEVICE_KEYS = {"backend": str, "kind": str, "options": dict}

#: a config file larger than this is refused unread (a real one is a few kB)
MAX_CONFIG_BYTES = 1 << 20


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
            list: "array", tuple: "array", type(None): "nothing"}.get(t, t.__name__)


def _a(noun: str) -> str:
    """``noun`` with its indefinite article ("an integer", "a number")."""
    return ("an " if noun[:1] in "aeiou" else "a ") + noun


def _type_ok(value: Any, expected: type) -> bool:
    if expected in (list, tuple):  # TOML arrays arrive as lists; a tuple default takes one
        return isinstance(value, (list, tuple))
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


def _validate(data: dict, schema: dict, prefix: str, path: str | None, *, top: bool = False) -> None:
    """Check ``data`` against ``schema``; ``top`` marks a whole file (or profile) table, where
    ``devices`` (free role names) and ``profiles`` are also allowed."""
    for key, value in data.items():
        dotted = f"{prefix}{key}"
        if top and key == "profiles":
            continue
        if top and key == "devices":
            if not isinstance(value, dict):
                raise ConfigError(f"'{dotted}' in {_where(path)} must be a table", key=dotted, path=path)
            for role, entry in value.items():
                _validate_device(f"{dotted}.{role}", entry, path)
            continue
        if key not in schema:
            extra = ["devices", "profiles"] if top else []
            raise _unknown(dotted, [f"{prefix}{k}" for k in [*schema, *extra]], path)
        expected = schema[key]
        if isinstance(expected, dict):
            if not isinstance(value, dict):
                raise ConfigError(f"config key '{dotted}' in {_where(path)} must be a table, "
                                  f"got {value!r}", key=dotted, path=path)
            _validate(value, expected, dotted + ".", path)
        elif not _type_ok(value, type(expected)):
            raise ConfigError(f"config key '{dotted}' in {_where(path)} must be "
                              f"{_a(_type_name(type(expected)))} (like {expected!r}), got {value!r}",
                              key=dotted, path=path)


def _validate_device(prefix: str, entry: Any, path: str | None) -> None:
    if not isinstance(entry, dict):
        raise ConfigError(f"'{prefix}' in {_where(path)} must be a table with backend = \"...\"",
                          key=prefix, path=path)
    for key, value in entry.items():
        if key not in _DEVICE_KEYS:
            raise _unknown(f"{prefix}.{key}", [f"{prefix}.{k}" for k in _DEVICE_KEYS], path)
        if not _type_ok(value, _DEVICE_KEYS[key]):
            raise ConfigError(f"config key '{prefix}.{key}' in {_where(path)} must be "
                              f"{_a(_type_name(_DEVICE_KEYS[key]))}, got {value!r}",
                              key=f"{prefix}.{key}", path=path)
        if key == "kind" and value not in KINDS:
            near = _nearest(value, list(KINDS))
            hint = f"; did you mean '{near}'?" if near else ""
            raise ConfigError(f"config key '{prefix}.kind' in {_where(path)} is {value!r}, not a "
                              f"device kind{hint} (kinds: {', '.join(KINDS)})",
                              key=f"{prefix}.kind", path=path, suggestion=near)


def _check_devices_complete(data: dict, path: str | None) -> None:
    """After merging: every role names a backend and (by ``kind`` or its own name) a kind."""
    for role, entry in data.get("devices", {}).items():
        if "backend" not in entry:
            raise ConfigError(f"'devices.{role}' in {_where(path)} has no backend = \"...\"; "
                              "name the backend that drives it (e.g. backend = \"sim\")",
                              key=f"devices.{role}.backend", path=path)
        if entry.get("kind", role) not in KINDS:
            near = _nearest(role, list(KINDS))
            raise ConfigError(f"device role '{role}' in {_where(path)} is not a device kind, so "
                              f"it needs kind = \"...\" (one of {', '.join(KINDS)})",
                              key=f"devices.{role}.kind", path=path, suggestion=near)


def _merge(base: dict, over: dict, *, top: bool = True) -> dict:
    """``over`` merged into a copy of ``base``. At the top level, a device entry that names a
    different backend replaces the old entry's backend and options (keeping its ``kind``):
    one backend's options mean nothing to another."""
    out = copy.deepcopy(base)
    for key, value in over.items():
        if top and key == "devices" and isinstance(value, dict):
            devices = out.setdefault("devices", {})
            for role, entry in value.items():
                old = devices.get(role)
                if old is None:
                    devices[role] = copy.deepcopy(entry)
                elif entry.get("backend", old.get("backend")) != old.get("backend"):
                    kept = {"kind": old["kind"]} if "kind" in old else {}
                    devices[role] = {**kept, **copy.deepcopy(entry)}
                else:
                    devices[role] = _merge(old, entry, top=False)
        elif isinstance(value, dict) and isinstance(out.get(key), dict):
            out[key] = _merge(out[key], value, top=False)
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
    #: where each value set by a layer came from (dotted key -> file path, "profile 'P' in
    #: FILE", "--set", ...); keys not in it come from the embedded default
    sources: dict[str, str] = field(default_factory=dict, compare=False, repr=False)

    def source_of(self, dotted: str) -> str:
        """Where the value of ``dotted`` came from (the longest recorded prefix wins)."""
        parts = dotted.split(".")
        for n in range(len(parts), 0, -1):
            src = self.sources.get(".".join(parts[:n]))
            if src is not None:
                return src
        return "<embedded default>"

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

    def with_overrides(self, overrides: dict[str, Any], source: str = "<overrides>") -> "Config":
        """A copy with ``overrides`` (a nested dict like the file) merged and validated;
        ``source`` names them in errors (the CLI passes ``--set``)."""
        if "profiles" in overrides:
            raise ConfigError(f"{source} cannot contain 'profiles'; select a profile with "
                              "--profile", key="profiles", path=source)
        _validate(overrides, _SCHEMA, "", source, top=True)
        merged = _merge(self.data, overrides)
        _check_devices_complete(merged, source)
        sources = {**self.sources, **_sources_of(overrides, source)}
        cfg = Config(merged, self.path, self.profile, self.profiles, sources)
        config_schema.check(merged, cfg.source_of)
        return cfg


_SCHEMA = {k: v for k, v in _default_data().items() if k != "devices"}


def _sources_of(data: dict, source: str, prefix: str = "") -> dict[str, str]:
    """dotted key -> ``source`` for every leaf (and empty table) of ``data``."""
    out: dict[str, str] = {}
    for key, value in data.items():
        dotted = f"{prefix}{key}"
        if isinstance(value, dict) and value:
            out.update(_sources_of(value, source, dotted + "."))
        else:
            out[dotted] = source
    return out


def default_config() -> Config:
    """The embedded default (every device simulated)."""
    return Config(_default_data(), None, None, ())


def load_config(path: str | os.PathLike | None = None, profile: str | None = None) -> Config:
    """Find, parse, validate and merge the configuration (see the module docstring)."""
    if path is None:
        path = os.environ.get("SEMGPBD_CONFIG") or None
        if path is None and Path("semgpbd.toml").is_file():
            path = "semgpbd.toml"
    profile_from = ""
    if profile is None:
        profile = os.environ.get("SEMGPBD_PROFILE") or None
        profile_from = " ($SEMGPBD_PROFILE)" if profile else ""  # named in messages
    base = _default_data()
    file_data: dict[str, Any] = {}
    spath = None if path is None else str(path)
    if spath is not None:
        try:
            with open(spath, "rb") as fh:
                st = os.fstat(fh.fileno())
                if stat.S_ISDIR(st.st_mode):
                    raise IsADirectoryError(spath)
                if not stat.S_ISREG(st.st_mode):  # /dev/zero, a FIFO: never ends
                    raise ConfigError(f"config file {spath} is not a regular file; pass a TOML file "
                                      "to --config", path=spath)
                text = fh.read(MAX_CONFIG_BYTES + 1)
                if len(text) > MAX_CONFIG_BYTES:
                    raise ConfigError(f"config file {spath} is too large (over {MAX_CONFIG_BYTES >> 20} "
                                      "MiB); a semgpbd config is a few kB of TOML", path=spath)
                file_data = tomllib.loads(text.decode("utf-8"))
        except FileNotFoundError:
            raise ConfigError(f"config file {spath} does not exist; pass an existing file to "
                              "--config or unset $SEMGPBD_CONFIG", path=spath) from None
        except tomllib.TOMLDecodeError as exc:
            raise ConfigError(f"config file {spath} is not valid TOML: {exc}", path=spath) from None
        except UnicodeDecodeError as exc:  # TOML is UTF-8 text; a binary or Latin-1 file is not
            raise ConfigError(f"config file {spath} is not UTF-8 text (byte {exc.start}: "
                              f"{exc.object[exc.start:exc.start + 1]!r}); TOML files are UTF-8",
                              path=spath) from None
        except IsADirectoryError:
            raise ConfigError(f"config file {spath} is a directory; pass a TOML file to --config",
                              path=spath) from None
        except OSError as exc:
            raise ConfigError(f"cannot read config file {spath}: {exc}", path=spath) from None
    _validate(file_data, _SCHEMA, "", spath, top=True)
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
        _validate(table, _SCHEMA, f"profiles.{name}.", spath, top=True)
    merged = _merge(base, {k: v for k, v in file_data.items() if k != "profiles"})
    if profile is not None:
        if profile not in profiles:
            near = _nearest(profile, list(profiles))
            hint = f"; did you mean '{near}'?" if near else ""
            raise ConfigError(f"profile '{profile}' is not defined in {_where(spath)}{profile_from}{hint} "
                              f"(defined: {', '.join(sorted(profiles)) or 'none'})",
                              key=f"profiles.{profile}", path=spath, suggestion=near)
        merged = _merge(merged, profiles[profile])
    _check_devices_complete(merged, spath)
    sources = _sources_of({k: v for k, v in file_data.items() if k != "profiles"}, _where(spath))
    if profile is not None:
        sources.update(_sources_of(profiles[profile], f"profile '{profile}'{profile_from} in {_where(spath)}"))
    cfg = Config(merged, spath, profile, tuple(sorted(profiles)), sources)
    config_schema.check(merged, cfg.source_of)
    return cfg


_PLAIN_TYPES = (str, int, float, bool, list, tuple, dict)


def _annotation_types(ann: Any) -> tuple[type, ...] | None:
    """The plain types a parameter annotation allows (``float``, ``str | None``,
    ``tuple[int, ...]``), or None when it is absent or anything fancier (then unchecked)."""
    if ann is inspect.Parameter.empty or ann is Any:
        return None
    options = typing.get_args(ann) if isinstance(ann, types.UnionType) \
        or typing.get_origin(ann) is typing.Union else (ann,)
    out = []
    for t in options:
        if t is type(None):
            out.append(type(None))
            continue
        t = typing.get_origin(t) or t
        if t not in _PLAIN_TYPES:
            return None
        out.append(t)
    return tuple(out)


def check_options(cls: type, options: dict[str, Any], where: str, path: str | None) -> None:
    """Check backend ``options`` against ``cls.__init__``'s keyword parameters and defaults.

    Unknown names (nearest parameter suggested), values of another type than the default,
    and required parameters left out raise ConfigError. ``clock`` is injected by
    :func:`semgpbd.create_device`, never configured. A constructor taking ``**kwargs``
    accepts any further name, so only its named parameters are checked.
    """
    try:
        sig = inspect.signature(cls.__init__, eval_str=True)
    except (NameError, SyntaxError, TypeError, AttributeError):  # unresolvable annotations
        try:
            sig = inspect.signature(cls.__init__)
        except (TypeError, ValueError):  # pragma: no cover - builtins
            return
    except ValueError:  # pragma: no cover - builtins
        return
    params = {n: p for n, p in sig.parameters.items()
              if n != "self" and p.kind in (p.KEYWORD_ONLY, p.POSITIONAL_OR_KEYWORD)}
    open_ended = any(p.kind is p.VAR_KEYWORD for p in sig.parameters.values())
    valid = [n for n in params if n != "clock"]
    if "clock" in options:
        raise ConfigError(f"'{where}.clock' in {_where(path)}: the clock is not a config option "
                          "(create_device(..., clock=...) injects it)", key=f"{where}.clock", path=path)
    for key, value in options.items():
        if key not in params:
            if open_ended:
                continue
            raise _unknown(f"{where}.{key}", [f"{where}.{v}" for v in valid], path)
        default = params[key].default
        has_default = default is not inspect.Parameter.empty and default is not None
        allowed = _annotation_types(params[key].annotation)
        if allowed is None and has_default:
            allowed = (type(default),)
        if allowed is not None and not any(_type_ok(value, t) for t in allowed):
            like = f" (like {default!r})" if has_default else ""
            raise ConfigError(f"config key '{where}.{key}' in {_where(path)} must be "
                              f"{' or '.join(_a(_type_name(t)) for t in allowed)}{like}, got {value!r}",
                              key=f"{where}.{key}", path=path)
    missing = [n for n in valid if params[n].default is inspect.Parameter.empty and n not in options]
    if missing:
        raise ConfigError(f"'{where}' in {_where(path)} lacks the required option(s) "
                          f"{', '.join(missing)} of {cls.__name__}; set {where}.{missing[0]} = ...",
                          key=f"{where}.{missing[0]}", path=path)
