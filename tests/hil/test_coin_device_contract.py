"""The Vibrotactile contract suite (tests/contract/test_vibrotactile.py), the same functions,
run with ``vibrotactile/coin-serial`` against the bracelet firmware (its host build as a
process, :class:`hil_fixtures.coin_serial.CoinDeviceProgram`) instead of the Python emulator."""

from __future__ import annotations

import importlib.util
import pathlib
import sys

import pytest

from semgpbd.drivers.vibrotactile import Vibrotactile

from hil_fixtures.coin_serial import CoinDeviceProgram, firmware_command
from hil_fixtures.pytest_plugin import _emulators

TESTS = pathlib.Path(__file__).resolve().parent.parent


def _load(rel: str, name: str, package: str):
    """Import a test module of another folder by path (tests/ is not a package)."""
    if package not in sys.modules:
        init = TESTS / rel.rsplit("/", 1)[0] / "__init__.py"
        spec = importlib.util.spec_from_file_location(package, init, submodule_search_locations=[str(init.parent)])
        mod = importlib.util.module_from_spec(spec)
        sys.modules[package] = mod
        spec.loader.exec_module(mod)
    if name not in sys.modules:
        spec = importlib.util.spec_from_file_location(name, TESTS / rel)
        mod = importlib.util.module_from_spec(spec)
        sys.modules[name] = mod
        spec.loader.exec_module(mod)
    return sys.modules[name]


_contract = _load("contract/test_vibrotactile.py", "tests.contract.test_vibrotactile", "tests.contract")
_registered = sys.modules["tests.contract._registered"]
BACKEND = "vibrotactile/coin-serial"

for _name in dir(_contract):
    if _name.startswith("test_") and _name != "test_the_bundled_vibrotactile_backends_are_registered":
        globals()[f"{_name}_on_firmware"] = getattr(_contract, _name)


@pytest.fixture(scope="module")
def firmware_host() -> list[str]:
    return firmware_command("host")


@pytest.fixture
def make_coin_bracelet(request, firmware_host):
    """The firmware in the emulator's place (the contract's coin rig asks for this fixture)."""
    def make(**options):
        return CoinDeviceProgram(firmware_host, model="coin-fw-under-contract", **options)
    yield from _emulators(request, make, "coin device program")


@pytest.fixture(params=[BACKEND])
def rig(request):
    yield from _registered.built_rig(request, {BACKEND: _contract._coin}, Vibrotactile, __file__)


def test_the_contract_rig_is_the_firmware(rig):
    """The model string reaches the backend only through the firmware's IDENTIFY reply."""
    with rig.make() as dev:
        assert dev.info.model == "coin-fw-under-contract"
