"""Backend registry and plugin manager, with test-local plugins (no sim needed)."""

from __future__ import annotations

import subprocess
import sys
import textwrap
import uuid

import pytest

from semgpbd import registry as registry_mod
from semgpbd.errors import BackendNotFoundError, BackendUnavailableError
from semgpbd.hookspecs import hookimpl
from semgpbd.registry import BackendRegistry, build_registry, get_registry, make_plugin_manager


class LocalBackend:
    """Stands in for a backend class; the registry only imports it, never instantiates."""


class LocalPlugin:
    """A plugin object; pluggy names a registered object by its ``__name__`` if it has one."""

    __name__ = "local-test-plugin"

    @hookimpl
    def semgpbd_register_backends(self, registry):
        registry.add("emg", "local", f"{__name__}:LocalBackend", description="a test double")
        registry.add("gripper", "ghost", "semgpbd_no_such_plugin_xyz.gripper:Ghost",
                     requires=("some_missing_pkg",))


def _registry(*plugins) -> BackendRegistry:
    return build_registry(make_plugin_manager(load_entrypoints=False, plugins=plugins))


@pytest.fixture
def probe_package(tmp_path, monkeypatch):
    """A throwaway importable package ``<name>`` with ``backend.Thing`` (unique per test)."""
    name = f"semgpbd_probe_{uuid.uuid4().hex[:10]}"
    pkg = tmp_path / name
    pkg.mkdir()
    (pkg / "__init__.py").write_text("IMPORTED = True\n")
    (pkg / "backend.py").write_text("class Thing:\n    pass\n")
    (pkg / "broken.py").write_text(
        "raise ImportError('libfoo.so.1: cannot open shared object file', name='libfoo')\n")
    monkeypatch.syspath_prepend(str(tmp_path))
    yield name
    for mod in [m for m in sys.modules if m == name or m.startswith(name + ".")]:
        del sys.modules[mod]


def test_plugin_backends_show_up_with_the_plugin_name():
    reg = _registry(LocalPlugin())
    spec = reg.get("emg", "local")
    assert spec.plugin == "local-test-plugin"
    assert spec.full_name == "emg/local"
    assert spec.description == "a test double"
    assert reg.load("emg", "local") is LocalBackend
    assert [s.full_name for s in reg.specs()] == ["emg/local", "gripper/ghost"]
    assert [s.full_name for s in reg.specs("gripper")] == ["gripper/ghost"]


def test_plugin_name_of_an_unnamed_object_is_what_pluggy_calls_it():
    class Anonymous:
        @hookimpl
        def semgpbd_register_backends(self, registry):
            registry.add("force", "anon", f"{__name__}:LocalBackend")

    plugin = Anonymous()
    pm = make_plugin_manager(load_entrypoints=False, plugins=(plugin,))
    assert build_registry(pm).get("force", "anon").plugin == pm.get_name(plugin)


def test_missing_module_is_not_imported_at_registration_only_at_load():
    reg = _registry(LocalPlugin())  # registering the ghost target did not fail
    spec = reg.get("gripper", "ghost")
    ok, why = spec.availability()
    assert not ok and "some_missing_pkg" in why
    with pytest.raises(BackendUnavailableError) as info:
        reg.load("gripper", "ghost")
    assert info.value.package == "some_missing_pkg"
    assert "pip install some_missing_pkg" in str(info.value)
    assert "gripper/ghost" in str(info.value)


def test_missing_target_module_names_the_module():
    reg = BackendRegistry()
    reg.add("teleop", "gone", "semgpbd_no_such_plugin_xyz.mouse:Mouse")
    ok, why = reg.get("teleop", "gone").availability()
    assert not ok and "semgpbd_no_such_plugin_xyz.mouse" in why
    with pytest.raises(BackendUnavailableError) as info:
        reg.load("teleop", "gone")
    assert info.value.package == "semgpbd_no_such_plugin_xyz"


def test_string_target_is_imported_only_on_load(probe_package):
    reg = BackendRegistry()
    reg.add("emg", "probe", f"{probe_package}.backend:Thing")
    ok, why = reg.get("emg", "probe").availability()
    assert (ok, why) == (True, "")
    # neither registering nor checking availability imported the plugin package
    assert probe_package not in sys.modules
    cls = reg.load("emg", "probe")
    assert cls.__name__ == "Thing"
    assert f"{probe_package}.backend" in sys.modules


def test_availability_of_a_missing_submodule_in_an_existing_package(probe_package):
    reg = BackendRegistry()
    reg.add("emg", "nosub", f"{probe_package}.nope:Thing")
    ok, why = reg.get("emg", "nosub").availability()
    assert not ok and f"{probe_package}.nope" in why
    assert probe_package not in sys.modules


def test_broken_import_becomes_backend_unavailable(probe_package):
    reg = BackendRegistry()
    reg.add("force", "broken", f"{probe_package}.broken:Sensor")
    with pytest.raises(BackendUnavailableError) as info:
        reg.load("force", "broken")
    assert "libfoo.so.1" in str(info.value)
    assert info.value.package == "libfoo"


def test_missing_class_in_existing_module(probe_package):
    reg = BackendRegistry()
    reg.add("emg", "noclass", f"{probe_package}.backend:Nothing")
    with pytest.raises(BackendUnavailableError, match="has no 'Nothing'"):
        reg.load("emg", "noclass")


def test_requires_given_as_one_string_means_one_package():
    reg = BackendRegistry()
    reg.add("emg", "ble", "semgpbd_no_such_plugin_xyz.ble:Band", requires="some_missing_pkg")
    assert reg.get("emg", "ble").requires == ("some_missing_pkg",)
    with pytest.raises(BackendUnavailableError) as info:
        reg.load("emg", "ble")
    assert info.value.package == "some_missing_pkg"


def test_dotted_requirement_with_missing_parent_is_unavailable_not_a_crash():
    reg = BackendRegistry()
    reg.add("emg", "dotted", f"{__name__}:LocalBackend", requires=("some_missing_pkg.sub",))
    assert reg.get("emg", "dotted").availability()[0] is False
    with pytest.raises(BackendUnavailableError):
        reg.load("emg", "dotted")


def test_unknown_backend_lists_the_known_names():
    reg = _registry(LocalPlugin())
    with pytest.raises(BackendNotFoundError) as info:
        reg.get("emg", "loacl")
    assert "emg/loacl" in str(info.value) and "local" in str(info.value)
    assert isinstance(info.value, LookupError)
    with pytest.raises(BackendNotFoundError, match=r"\(none\)"):
        reg.load("arm", "iiwa")


@pytest.mark.parametrize("call", [
    lambda r: r.add("emgg", "x", "m:C"),
    lambda r: r.get("emgg", "x"),
    lambda r: r.load("emgg", "x"),
    lambda r: r.specs("emgg"),
])
def test_unknown_kind_is_a_value_error_listing_the_kinds(call):
    with pytest.raises(ValueError, match="unknown device kind 'emgg'.*'emg'"):
        call(BackendRegistry())


@pytest.mark.parametrize("target", ["module_only", ":Class", "module:", "a:b:c", 42])
def test_malformed_target_is_refused_at_registration(target):
    with pytest.raises(ValueError, match="module:Class"):
        BackendRegistry().add("emg", "x", target)


@pytest.mark.parametrize("name", ["", "emg/sim", "two words", " sim"])
def test_malformed_backend_name_is_refused(name):
    with pytest.raises(ValueError, match="backend name"):
        BackendRegistry().add("emg", name, "m:C")


def test_duplicate_registration_with_another_target_marks_the_second_plugin_broken():
    class Other:
        __name__ = "other-plugin"

        @hookimpl
        def semgpbd_register_backends(self, registry):
            registry.add("emg", "local", "elsewhere:Backend")

    reg = _registry(LocalPlugin(), Other())
    # the first registration stands; the clash is reported against the plugin that caused it
    assert reg.get("emg", "local").plugin == "local-test-plugin"
    msg = reg.broken["other-plugin"]
    assert "emg/local" in msg and "elsewhere:Backend" in msg and "local-test-plugin" in msg


def test_plugin_whose_hook_raises_does_not_take_others_down():
    class Faulty:
        __name__ = "faulty-plugin"

        @hookimpl
        def semgpbd_register_backends(self, registry):
            registry.add("gripper", "half", "somewhere:Half")
            raise RuntimeError("bug in a third-party plugin")

    reg = _registry(LocalPlugin(), Faulty())
    assert reg.get("emg", "local").plugin == "local-test-plugin"
    assert "bug in a third-party plugin" in reg.broken["faulty-plugin"]
    with pytest.raises(BackendNotFoundError):  # its half-done registrations are dropped
        reg.get("gripper", "half")


def test_entry_point_that_fails_to_import_is_recorded_and_skipped(monkeypatch):
    from importlib import metadata

    good = metadata.EntryPoint("sim", "semgpbd_sim", "semgpbd")
    bad = metadata.EntryPoint("broken", "semgpbd_no_such_module_qq", "semgpbd")
    monkeypatch.setattr(metadata, "entry_points", lambda group=None: [bad, good] if group == "semgpbd" else [])
    monkeypatch.delenv("SEMGPBD_DISABLE_PLUGINS", raising=False)
    reg = build_registry(make_plugin_manager())
    assert "semgpbd_no_such_module_qq" in reg.broken["broken"]
    assert reg.get("emg", "sim").plugin == "sim"


def test_same_registration_twice_is_harmless():
    reg = BackendRegistry()
    reg.add("emg", "x", "m:C")
    reg.add("emg", "x", "m:C")
    assert len(reg.specs()) == 1


def test_hookimpl_may_ask_for_no_arguments():
    class Quiet:
        __name__ = "quiet"

        @hookimpl
        def semgpbd_register_backends(self):  # pluggy allows impls to take fewer args
            pass

    assert _registry(Quiet(), LocalPlugin()).get("emg", "local").plugin == "local-test-plugin"


def test_disable_plugins_env_loads_no_entry_points(monkeypatch):
    monkeypatch.setenv("SEMGPBD_DISABLE_PLUGINS", "1")
    pm = make_plugin_manager()
    assert pm.get_plugin("sim") is None
    assert pm.list_name_plugin() == []
    assert build_registry(pm).specs() == []


def test_disable_plugins_by_name_blocks_only_those(monkeypatch):
    monkeypatch.setenv("SEMGPBD_DISABLE_PLUGINS", "sim, other")
    pm = make_plugin_manager()
    assert pm.is_blocked("sim") and pm.get_plugin("sim") is None


@pytest.mark.parametrize("value", ["", "0", "false", "no"])
def test_disable_plugins_off_values_load_them(monkeypatch, value):
    monkeypatch.setenv("SEMGPBD_DISABLE_PLUGINS", value)
    pm = make_plugin_manager()
    assert pm.get_plugin("sim") is not None
    assert not pm.is_blocked("0")


def test_test_plugins_still_register_when_entry_points_are_disabled(monkeypatch):
    monkeypatch.setenv("SEMGPBD_DISABLE_PLUGINS", "1")
    reg = build_registry(make_plugin_manager(plugins=(LocalPlugin(),)))
    assert [s.full_name for s in reg.specs()] == ["emg/local", "gripper/ghost"]


def test_default_registry_has_the_bundled_sim_plugin(monkeypatch):
    monkeypatch.delenv("SEMGPBD_DISABLE_PLUGINS", raising=False)
    monkeypatch.setattr(registry_mod, "_registry", None)  # build afresh; restored afterwards
    reg = get_registry()
    assert get_registry() is reg  # cached
    emg, vib = reg.get("emg", "sim"), reg.get("vibrotactile", "sim")
    assert emg.plugin == "sim" and vib.plugin == "sim"
    assert emg.target == "semgpbd_sim.emg_source:SimEmgSource"
    assert vib.target == "semgpbd_sim.vibrotactile:SimVibrotactile"
    assert get_registry(refresh=True) is not reg


def test_listing_backends_imports_no_backend_module_or_heavy_dependency():
    # a fresh interpreter, so modules other tests imported do not hide an eager import
    code = textwrap.dedent("""
        import os, sys
        os.environ.pop("SEMGPBD_DISABLE_PLUGINS", None)
        from semgpbd.registry import get_registry
        for spec in get_registry().specs():
            spec.availability()
        heavy = [m for m in ("semgpbd_sim.emg_source", "semgpbd_sim.vibrotactile", "pybullet",
                             "bleak", "can", "serial") if m in sys.modules]
        print(heavy)
    """)
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == "[]"
