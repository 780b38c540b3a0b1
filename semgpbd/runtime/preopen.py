"""Checks on the configured device roles that need no device opened.

A session opens its devices one after another (the armband, the vibration motor, the arm,
...); a role naming a backend nobody registered, or one whose optional package is missing,
used to surface only when its turn came, with the devices before it already open (and, for
``teach``, the gripper already moved). :func:`check_roles` finds those before the first
device opens, and the options of each role against its backend's constructor.
"""

from __future__ import annotations

from semgpbd.config import Config
from semgpbd.config import check_options as config_check_options
from semgpbd.errors import BackendUnavailableError, ConfigError

__all__ = ["check_roles"]


def check_roles(cfg: Config, roles: list[str] | tuple[str, ...], *, check_options: bool = True) -> None:
    """ConfigError for a configured role among ``roles`` whose backend is not registered or
    whose options its constructor would refuse (names, types, required ones);
    BackendUnavailableError when it is registered but cannot be imported here."""
    from semgpbd.errors import BackendNotFoundError
    from semgpbd.registry import get_registry

    reg = get_registry()
    for role in roles:
        if role not in cfg.roles():
            continue
        kind, backend, _ = cfg.device(role)
        try:
            spec = reg.get(kind, backend)
        except BackendNotFoundError as exc:
            raise ConfigError(f"devices.{role}.backend = {backend!r} from "
                              f"{cfg.source_of(f'devices.{role}.backend')}: {exc}",
                              key=f"devices.{role}.backend", path=cfg.path) from None
        ok, why = spec.availability()
        if not ok:
            raise BackendUnavailableError(f"devices.{role} ({kind}/{backend}) cannot be used here: {why}")
        if check_options:
            _, _, options = cfg.device(role)
            where = cfg.source_of(f"devices.{role}.options")
            try:
                config_check_options(reg.load(kind, backend), options, f"devices.{role}.options", where)
            except ConfigError as exc:  # name the layer that set the offending option
                src = cfg.source_of(exc.key) if exc.key else where
                raise ConfigError(str(exc).replace(f" in {where}", f" from {src}", 1),
                                  key=exc.key, path=src, suggestion=exc.suggestion) from None
