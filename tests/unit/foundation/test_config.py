"""Config: file lookup, merging, profiles, validation with suggestions; device creation."""

from __future__ import annotations

import textwrap

import pytest

import semgpbd
from semgpbd.clock import SimClock
from semgpbd.config import check_options, default_config, load_config
from semgpbd.drivers import EmgSource
from semgpbd.errors import ConfigError, DeviceTimeoutError
from semgpbd.hookspecs import hookimpl
from semgpbd.registry import build_registry, make_plugin_manager


@pytest.fixture(autouse=True)
def _clean_env(monkeypatch, tmp_path):
    """No stray $SEMGPBD_CONFIG / $SEMGPBD_PROFILE, and a cwd without a semgpbd.toml."""
    monkeypatch.delenv("SEMGPBD_CONFIG", raising=False)
    monkeypatch.delenv("SEMGPBD_PROFILE", raising=False)
    cwd = tmp_path / "cwd"
    cwd.mkdir()
    monkeypatch.chdir(cwd)


@pytest.fixture
def write(tmp_path):
    def _write(text: str, name: str = "lab.toml") -> str:
        p = tmp_path / name
        p.write_text(textwrap.dedent(text), encoding="utf-8")
        return str(p)
    return _write


# -- lookup and merging ---------------------------------------------------------------------
def test_no_file_means_the_embedded_default_with_every_device_simulated():
    cfg = load_config()
    assert cfg.path is None and cfg.profile is None
    assert cfg.data == default_config().data
    assert cfg.roles()  # the default configures devices
    for role in cfg.roles():
        kind, backend, _ = cfg.device(role)
        assert backend == "sim" or backend.startswith("sim-"), (role, backend)
        assert kind in semgpbd.registry.KINDS


def test_default_backends_are_registered_by_the_bundled_plugin():
    reg = build_registry(make_plugin_manager())
    cfg = default_config()
    for role in cfg.roles():
        kind, backend, _ = cfg.device(role)
        assert reg.get(kind, backend).plugin == "sim"


def test_file_is_merged_over_the_default(write):
    cfg = load_config(write("""
        [emg]
        mains_hz = 60
        [devices.emg.options]
        chunk_size = 20
    """))
    assert cfg.get("emg.mains_hz") == 60
    assert cfg.get("emg.notch_q") == default_config().get("emg.notch_q")  # kept
    assert cfg.get("session") == default_config().get("session")
    kind, backend, opts = cfg.device("emg")
    assert (kind, backend) == ("emg", "sim")
    assert opts["chunk_size"] == 20
    assert opts["sample_rate"] == default_config().device("emg")[2]["sample_rate"]  # same backend: kept


def test_profile_is_merged_over_the_file(write):
    path = write("""
        [emg]
        mains_hz = 60
        notch_q = 25.0
        [profiles.lab.emg]
        notch_q = 35.0
        [profiles.lab.devices.emg]
        backend = "cerebro"
        options = { port = "/dev/ttyUSB0" }
        [profiles.eu.emg]
        mains_hz = 50
    """)
    cfg = load_config(path, profile="lab")
    assert cfg.profile == "lab" and cfg.profiles == ("eu", "lab")
    assert cfg.get("emg.mains_hz") == 60      # from the file
    assert cfg.get("emg.notch_q") == 35.0     # the profile wins
    assert cfg.device("emg") == ("emg", "cerebro", {"port": "/dev/ttyUSB0"})
    plain = load_config(path)
    assert plain.get("emg.notch_q") == 25.0 and plain.device("emg")[1] == "sim"


def test_new_backend_drops_the_default_backend_options(write):
    cfg = load_config(write("""
        [devices.emg]
        backend = "oymotion"
    """))
    assert cfg.device("emg") == ("emg", "oymotion", {})


def test_new_backend_in_a_profile_keeps_the_roles_kind(write):
    cfg = load_config(write("""
        [devices.left_wrist]
        kind = "vibrotactile"
        backend = "sim"
        options = { gain = 1.0 }
        [profiles.lab.devices.left_wrist]
        backend = "hi5"
    """), profile="lab")
    assert cfg.device("left_wrist") == ("vibrotactile", "hi5", {})


def test_config_env_var_names_the_file(write, monkeypatch):
    path = write("[session]\nseed = 7\n")
    monkeypatch.setenv("SEMGPBD_CONFIG", path)
    cfg = load_config()
    assert cfg.path == path and cfg.get("session.seed") == 7
    other = write("[session]\nseed = 8\n", name="other.toml")
    assert load_config(other).get("session.seed") == 8  # an explicit path beats the env


def test_profile_env_var_selects_the_profile(write, monkeypatch):
    path = write("[profiles.lab.session]\nseed = 3\n[profiles.home.session]\nseed = 4\n")
    monkeypatch.setenv("SEMGPBD_PROFILE", "lab")
    assert load_config(path).get("session.seed") == 3
    assert load_config(path, profile="home").get("session.seed") == 4  # explicit beats env


def test_semgpbd_toml_in_the_current_directory_is_found(monkeypatch, tmp_path):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "semgpbd.toml").write_text("[session]\nseed = 11\n")
    cfg = load_config()
    assert cfg.path is not None and cfg.path.endswith("semgpbd.toml")
    assert cfg.get("session.seed") == 11


def test_env_var_beats_the_current_directory(monkeypatch, tmp_path, write):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "semgpbd.toml").write_text("[session]\nseed = 11\n")
    monkeypatch.setenv("SEMGPBD_CONFIG", write("[session]\nseed = 12\n"))
    assert load_config().get("session.seed") == 12


# -- validation -----------------------------------------------------------------------------
@pytest.mark.parametrize("text,key,suggestion", [
    ("[sesion]\nseed = 1\n", "sesion", "session"),
    ("[device.emg]\nbackend = 'sim'\n", "device", "devices"),
    ("[emg]\nmains_hzz = 60\n", "emg.mains_hzz", "emg.mains_hz"),
    ("[calibration]\nnmf_restart = 3\n", "calibration.nmf_restart", "calibration.nmf_restarts"),
    ("[devices.emg]\nbackend = 'sim'\noptoins = {}\n", "devices.emg.optoins", "devices.emg.options"),
    ("[profiles.lab.emg]\nmains_hzz = 60\n", "profiles.lab.emg.mains_hzz",
     "profiles.lab.emg.mains_hz"),
])
def test_unknown_key_names_key_file_and_nearest_valid_key(write, text, key, suggestion):
    path = write(text)
    with pytest.raises(ConfigError) as info:
        load_config(path)
    e = info.value
    assert (e.key, e.path, e.suggestion) == (key, path, suggestion)
    msg = str(e)
    assert f"'{key}'" in msg and path in msg and f"did you mean '{suggestion}'" in msg


def test_unknown_key_without_a_near_match_lists_the_valid_keys(write):
    with pytest.raises(ConfigError) as info:
        load_config(write("[emg]\nzzzzzz = 1\n"))
    assert info.value.suggestion is None
    assert "did you mean" not in str(info.value)
    assert "mains_hz" in str(info.value)  # the valid keys are listed


@pytest.mark.parametrize("text,key", [
    ('[emg]\nmains_hz = "fifty"\n', "emg.mains_hz"),
    ("[emg]\nhighpass_order = 4.5\n", "emg.highpass_order"),
    ("[emg]\nmains_hz = true\n", "emg.mains_hz"),
    ("emg = 5\n", "emg"),
    ("[emg.mains_hz]\nx = 1\n", "emg.mains_hz"),
    ("[devices.emg]\nbackend = 3\n", "devices.emg.backend"),
    ("[devices.emg]\nbackend = 'sim'\noptions = 'fast'\n", "devices.emg.options"),
    ("devices = 1\n", "devices"),
])
def test_wrong_type_names_key_file_and_expected_type(write, text, key):
    path = write(text)
    with pytest.raises(ConfigError) as info:
        load_config(path)
    assert info.value.key == key and info.value.path == path
    assert f"'{key}'" in str(info.value) and path in str(info.value)


def test_wrong_type_message_says_what_was_expected_and_got(write):
    with pytest.raises(ConfigError, match=r"must be a number \(like 50\.0\), got 'fifty'"):
        load_config(write('[emg]\nmains_hz = "fifty"\n'))


def test_integer_is_accepted_where_a_number_is_expected(write):
    assert load_config(write("[session]\nrate_hz = 500\n")).get("session.rate_hz") == 500


def test_unknown_device_kind_suggests_the_nearest(write):
    with pytest.raises(ConfigError) as info:
        load_config(write("[devices.left]\nkind = 'vibro'\nbackend = 'sim'\n"))
    assert info.value.key == "devices.left.kind" and info.value.suggestion == "vibrotactile"


def test_role_that_is_not_a_kind_needs_a_kind(write):
    with pytest.raises(ConfigError) as info:
        load_config(write("[devices.left_wrist]\nbackend = 'sim'\n"))
    assert info.value.key == "devices.left_wrist.kind"


def test_new_role_without_a_backend_is_an_error(write):
    with pytest.raises(ConfigError) as info:
        load_config(write("[devices.force]\noptions = { address = 'can://virtual/0' }\n"))
    assert info.value.key == "devices.force.backend"


def test_unknown_profile_suggests_the_nearest(write):
    path = write("[profiles.lab.session]\nseed = 1\n")
    with pytest.raises(ConfigError) as info:
        load_config(path, profile="labb")
    e = info.value
    assert e.key == "profiles.labb" and e.path == path and e.suggestion == "lab"
    assert "did you mean 'lab'" in str(e) and path in str(e)


def test_profile_from_env_must_exist_even_without_a_file(monkeypatch):
    monkeypatch.setenv("SEMGPBD_PROFILE", "lab")
    with pytest.raises(ConfigError, match="profile 'lab' is not defined"):
        load_config()


@pytest.mark.parametrize("text", ["profiles = 1\n", "[profiles]\nlab = 1\n",
                                  "[profiles.a.profiles.b]\nx = 1\n"])
def test_malformed_profiles_are_errors(write, text):
    with pytest.raises(ConfigError):
        load_config(write(text))


def test_invalid_toml_names_the_file(write):
    path = write("[emg\nmains_hz = 50\n")
    with pytest.raises(ConfigError) as info:
        load_config(path)
    assert info.value.path == path and path in str(info.value) and "TOML" in str(info.value)


def test_missing_file_is_an_error_not_the_default(tmp_path):
    path = str(tmp_path / "nope.toml")
    with pytest.raises(ConfigError) as info:
        load_config(path)
    assert info.value.path == path and "does not exist" in str(info.value)


def test_missing_file_from_env_is_an_error(monkeypatch, tmp_path):
    monkeypatch.setenv("SEMGPBD_CONFIG", str(tmp_path / "nope.toml"))
    with pytest.raises(ConfigError, match="SEMGPBD_CONFIG"):
        load_config()


def test_get_of_an_absent_key_suggests_the_nearest():
    with pytest.raises(ConfigError) as info:
        default_config().get("emg.mains")
    assert info.value.suggestion == "emg.mains_hz"


def test_unknown_role_suggests_the_nearest():
    with pytest.raises(ConfigError) as info:
        default_config().device("emgg")
    assert info.value.suggestion == "devices.emg"


def test_get_returns_a_copy():
    cfg = default_config()
    cfg.get("emg")["mains_hz"] = 1.0
    assert cfg.get("emg.mains_hz") == 50.0


def test_with_overrides_merges_and_validates():
    cfg = default_config().with_overrides({"emg": {"mains_hz": 60.0},
                                           "devices": {"emg": {"options": {"script": "fig2"}}}})
    assert cfg.get("emg.mains_hz") == 60.0
    assert cfg.device("emg")[2]["script"] == "fig2"
    assert cfg.device("emg")[2]["sample_rate"] == 1000.0
    with pytest.raises(ConfigError) as info:
        default_config().with_overrides({"emg": {"mains_hzz": 60.0}})
    assert info.value.suggestion == "emg.mains_hz"


def test_backend_options_named_devices_are_plain_options(write):
    # only the top-level 'devices' table holds roles; an option of that name merges normally
    cfg = load_config(write("""
        [devices.emg.options.devices]
        left = 1
        [profiles.p.devices.emg.options.devices]
        left = 2
    """), profile="p")
    assert cfg.device("emg")[2]["devices"] == {"left": 2}


# -- backend options against the constructor ------------------------------------------------
class Band:
    def __init__(self, address: str, *, sample_rate: float = 1000.0, channels: tuple = (0, 1),
                 realtime: bool = False, label=None, name: str | None = None,
                 gains: list[float] | None = None, clock=None) -> None:
        pass


class OpenBand:
    def __init__(self, *, sample_rate: float = 1000.0, **kw) -> None:
        pass


def test_check_options_accepts_good_options():
    check_options(Band, {"address": "ble://AA:BB:CC:DD:EE:FF", "sample_rate": 500,
                         "channels": [0, 1, 2], "realtime": True, "label": 3, "name": "left",
                         "gains": [1.0, 2.0]}, "devices.emg.options",
                  "lab.toml")


def test_check_options_unknown_option_suggests_the_parameter():
    with pytest.raises(ConfigError) as info:
        check_options(Band, {"address": "x", "sample_rat": 500.0}, "devices.emg.options", "lab.toml")
    e = info.value
    assert e.key == "devices.emg.options.sample_rat"
    assert e.suggestion == "devices.emg.options.sample_rate"
    assert "lab.toml" in str(e)


@pytest.mark.parametrize("key,value", [("sample_rate", "fast"), ("realtime", 1),
                                       ("channels", 3), ("address", 5), ("name", 5),
                                       ("gains", 1.0)])
def test_check_options_wrong_type(key, value):
    opts = {"address": "x", key: value}
    with pytest.raises(ConfigError) as info:
        check_options(Band, opts, "devices.emg.options", "lab.toml")
    assert info.value.key == f"devices.emg.options.{key}"


def test_check_options_required_option_missing():
    with pytest.raises(ConfigError) as info:
        check_options(Band, {}, "devices.emg.options", "lab.toml")
    assert info.value.key == "devices.emg.options.address"


def test_check_options_clock_is_not_configurable():
    with pytest.raises(ConfigError, match="clock"):
        check_options(Band, {"address": "x", "clock": "sim"}, "devices.emg.options", None)


def test_check_options_with_kwargs_still_checks_named_parameters():
    check_options(OpenBand, {"anything": 1}, "devices.emg.options", None)
    with pytest.raises(ConfigError):
        check_options(OpenBand, {"sample_rate": "fast"}, "devices.emg.options", None)


# -- create_device / open_device with a test-local backend ----------------------------------
class LocalEmg(EmgSource):
    backend = "local"

    def __init__(self, *, sample_rate: float = 100.0, channels: int = 2, clock=None) -> None:
        super().__init__(clock=clock)
        self._rate, self._ch = sample_rate, channels

    sample_rate = property(lambda self: self._rate)
    channels = property(lambda self: self._ch)

    def _open(self): pass
    def _start(self): pass
    def _stop(self): pass

    def _read(self, timeout):
        raise DeviceTimeoutError("no data")


class ForwardingEmg(LocalEmg):
    """Takes the clock through ``**kw`` only."""

    def __init__(self, *, sample_rate: float = 100.0, **kw) -> None:
        super().__init__(sample_rate=sample_rate, **kw)


class NoClockEmg(LocalEmg):
    def __init__(self, *, sample_rate: float = 100.0) -> None:
        super().__init__(sample_rate=sample_rate)


class NotAnEmg:
    pass


class LocalPlugin:
    __name__ = "local"

    @hookimpl
    def semgpbd_register_backends(self, registry):
        for name, cls in [("local", "LocalEmg"), ("fwd", "ForwardingEmg"),
                          ("noclock", "NoClockEmg"), ("wrong", "NotAnEmg")]:
            registry.add("emg", name, f"{__name__}:{cls}")


@pytest.fixture
def reg():
    return build_registry(make_plugin_manager(load_entrypoints=False, plugins=(LocalPlugin(),)))


def test_create_device_builds_the_configured_backend(write, reg):
    path = write("[devices.emg]\nbackend = 'local'\noptions = { sample_rate = 250.0 }\n")
    clock = SimClock(5.0)
    dev = semgpbd.create_device("emg", path, clock=clock, registry=reg, channels=4)
    assert isinstance(dev, LocalEmg) and not dev.is_open
    assert (dev.sample_rate, dev.channels) == (250.0, 4)
    assert dev.clock is clock


@pytest.mark.parametrize("backend", ["fwd", "noclock"])
def test_create_device_hands_over_the_clock_however_the_backend_takes_it(reg, backend):
    cfg = default_config().with_overrides({"devices": {"emg": {"backend": backend}}})
    clock = SimClock()
    dev = semgpbd.create_device("emg", cfg, clock=clock, registry=reg)
    assert dev.clock is clock


def test_create_device_checks_options_against_the_backend(write, reg):
    path = write("[devices.emg]\nbackend = 'local'\noptions = { sample_rat = 250.0 }\n")
    with pytest.raises(ConfigError) as info:
        semgpbd.create_device("emg", path, registry=reg)
    assert info.value.suggestion == "devices.emg.options.sample_rate" and info.value.path == path


def test_create_device_refuses_a_class_of_the_wrong_kind(reg):
    cfg = default_config().with_overrides({"devices": {"emg": {"backend": "wrong"}}})
    with pytest.raises(semgpbd.BackendUnavailableError, match="does not implement EmgSource"):
        semgpbd.create_device("emg", cfg, registry=reg)


def test_create_device_unknown_backend(reg):
    cfg = default_config().with_overrides({"devices": {"emg": {"backend": "lcoal"}}})
    with pytest.raises(semgpbd.BackendNotFoundError, match="local"):
        semgpbd.create_device("emg", cfg, registry=reg)


def test_open_device_opens_and_closes_with_the_given_registry(reg):
    cfg = default_config().with_overrides({"devices": {"emg": {"backend": "local"}}})
    with semgpbd.open_device("emg", cfg, registry=reg, clock=SimClock()) as dev:
        assert isinstance(dev, LocalEmg) and dev.is_open
    assert not dev.is_open
