"""The declared config schema: complete, checked at load after file + profile + --set, and
every refusal names the key, the real source and the allowed range (issue 12 items 2, 7)."""

from __future__ import annotations

import math
import textwrap

import pytest

from semgpbd import config_schema
from semgpbd.config import default_config, load_config
from semgpbd.errors import ConfigError


@pytest.fixture(autouse=True)
def _clean_env(monkeypatch, tmp_path):
    monkeypatch.delenv("SEMGPBD_CONFIG", raising=False)
    monkeypatch.delenv("SEMGPBD_PROFILE", raising=False)
    cwd = tmp_path / "cwd"
    cwd.mkdir()
    monkeypatch.chdir(cwd)


def _leaves(node, prefix=""):
    for k, v in node.items():
        if isinstance(v, dict) and v:
            yield from _leaves(v, f"{prefix}{k}.")
        else:
            yield f"{prefix}{k}"


def test_every_key_of_the_embedded_default_is_declared():
    missing = [k for k in _leaves(default_config().data) if config_schema.find(k) is None]
    assert missing == []


def test_every_declared_key_is_in_the_embedded_default():
    data = default_config().data
    have = set(_leaves(data))
    for key in config_schema.KEYS:
        if "*" in key.name:
            continue
        assert key.name in have, f"schema key {key.name} is not in default_config.toml"


def test_every_entry_has_a_meaning_and_safety_values_are_bounded():
    for key in config_schema.KEYS:
        assert key.meaning.strip(), key.name
        if key.safety:
            assert key.lo is not None and key.hi is not None, key.name
            assert math.isfinite(key.lo) and math.isfinite(key.hi), key.name


def test_the_embedded_default_passes_the_schema():
    config_schema.check(default_config().data, lambda _k: "<embedded default>")


# item 7 examples, and the safety values of item 2: (key, TOML value)
BAD = [
    ("emg.mains_hz", "0"), ("emg.mains_hz", "nan"), ("emg.mains_hz", "-50"), ("emg.mains_hz", "55"),
    ("emg.highpass_hz", "600"), ("emg.highpass_hz", "0"), ("emg.highpass_hz", "inf"),
    ("calibration.cycles", "0"), ("session.rate_hz", "0"), ("session.rate_hz", "nan"),
    ("session.seed", "-1"), ("control.stiff", "[1, 2]"), ("control.stiff", "[1, 2, 3, 4, 5, nan]"),
    ("control.damping", "[120, 120, 120, 1.5, 1.5, -1]"), ("control.soft", "[0, 1, 1, 1, 1, 1]"),
    ("replay.workspace_min", "[0, 0]"), ("replay.workspace_max", "[1, 1, inf]"),
    ("replay.workspace_min", "[2, -1, 0.05]"),  # min > max on x
    ("feedback.short_s", "-1"), ("feedback.short_s", "2.0"),  # longer than long_s
    ("replay.max_force_n", "nan"), ("replay.max_force_n", "-5"), ("replay.max_force_n", "inf"),
    ("replay.max_force_n", "0"), ("replay.max_force_n", "1e9"), ("replay.max_speed_m_s", "nan"),
    ("replay.speed", "0"), ("replay.speed", "nan"), ("replay.force_n", "-inf"),
    ("programming.mode_timeout_s", "nan"), ("programming.request_timeout_s", "inf"),
    ("programming.stall_timeout_s", "-0.1"), ("programming.mode", '"fssm"'),
    ("programming.tau_cc", "1.0"), ("emg.highpass_order", "0"),
    ("devices.emg.options.sample_rate", "nan"), ("devices.emg.options.sample_rate", "100"),
]


def _toml_table(key: str, value: str) -> str:
    section, _, leaf = key.rpartition(".")
    return f"[{section}]\n{leaf} = {value}\n"


@pytest.mark.parametrize("key,value", BAD, ids=[f"{k}={v}" for k, v in BAD])
def test_bad_value_from_a_file_names_key_file_and_range(tmp_path, key, value):
    p = tmp_path / "lab.toml"
    p.write_text(_toml_table(key, value), encoding="utf-8")
    with pytest.raises(ConfigError) as ei:
        load_config(str(p))
    msg = str(ei.value)
    assert "\n" not in msg
    assert key in msg and str(p) in msg, msg


@pytest.mark.parametrize("key,value", BAD, ids=[f"{k}={v}" for k, v in BAD])
def test_bad_value_from_set_names_set_not_the_embedded_default(key, value):
    import tomllib

    node: dict = {}
    parts = key.split(".")
    cur = node
    for p in parts[:-1]:
        cur = cur.setdefault(p, {})
    cur[parts[-1]] = tomllib.loads(f"v = {value}")["v"]
    with pytest.raises(ConfigError) as ei:
        load_config().with_overrides(node, source="--set")
    msg = str(ei.value)
    assert key in msg and f"{key} = " in msg or f"'{key}' = " in msg, msg
    assert f"from --set" in msg, msg


def test_bad_value_from_a_profile_names_the_profile(tmp_path):
    p = tmp_path / "lab.toml"
    p.write_text(textwrap.dedent("""
        [profiles.careful.replay]
        max_force_n = nan
    """), encoding="utf-8")
    load_config(str(p))  # the profile is not selected: fine
    with pytest.raises(ConfigError) as ei:
        load_config(str(p), "careful")
    assert "profile 'careful'" in str(ei.value) and str(p) in str(ei.value)
    assert ei.value.key == "replay.max_force_n"


def test_message_names_the_allowed_range():
    with pytest.raises(ConfigError) as ei:
        load_config().with_overrides({"replay": {"max_force_n": -5.0}}, source="--set")
    assert config_schema.range_text(config_schema.find("replay.max_force_n")) in str(ei.value)
    assert "N" in str(ei.value)


def test_programming_mode_from_set_names_set():
    with pytest.raises(ConfigError) as ei:
        load_config().with_overrides({"programming": {"mode": "fssm"}}, source="--set")
    assert "--set" in str(ei.value) and "fsm" in str(ei.value)
    assert "<embedded default>" not in str(ei.value)


def test_a_value_fixed_by_a_later_layer_is_accepted(tmp_path):
    """The check runs on the merged tree: a file's bad value overridden by --set is never used."""
    p = tmp_path / "lab.toml"
    p.write_text("[feedback]\nlong_s = 0.2\n", encoding="utf-8")  # below short_s = 0.25 alone
    with pytest.raises(ConfigError):
        load_config(str(p))
    p.write_text("[feedback]\nlong_s = 0.5\n", encoding="utf-8")
    cfg = load_config(str(p)).with_overrides({"feedback": {"short_s": 0.1}}, source="--set")
    assert cfg.get("feedback.short_s") == 0.1 and cfg.get("feedback.long_s") == 0.5


def test_rule_message_names_each_value_and_its_source(tmp_path):
    p = tmp_path / "lab.toml"
    p.write_text("[replay]\nworkspace_max = [1.0, 1.0, 0.01]\n", encoding="utf-8")
    with pytest.raises(ConfigError) as ei:
        load_config(str(p))
    msg = str(ei.value)
    assert "workspace_min" in msg and "workspace_max" in msg
    assert "<embedded default>" in msg and str(p) in msg


def test_sources_follow_the_layers(tmp_path):
    p = tmp_path / "lab.toml"
    p.write_text("[emg]\nmains_hz = 60\n[profiles.x.emg]\nnotch_q = 20.0\n", encoding="utf-8")
    cfg = load_config(str(p), "x").with_overrides({"session": {"seed": 3}}, source="--set")
    assert cfg.source_of("emg.mains_hz") == str(p)
    assert "profile 'x'" in cfg.source_of("emg.notch_q")
    assert cfg.source_of("session.seed") == "--set"
    assert cfg.source_of("emg.highpass_hz") == "<embedded default>"


def test_explain_rows_and_unknown_key():
    rows = config_schema.explain_rows("replay.max_force_n")
    assert len(rows) == 1 and rows[0]["unit"] == "N" and rows[0]["range"] == "(0, 200]"
    assert {r["key"] for r in config_schema.explain_rows("replay")} >= {"replay.speed", "replay.max_force_n"}
    with pytest.raises(ConfigError, match="replay.max_force_n"):
        config_schema.explain_rows("replay.max_forse_n")


@pytest.mark.parametrize("text", ["[calibration]\ncycles = 2.5\n", "[emg]\nhighpass_order = \"4\"\n",
                                  "[devices.emg.options]\nchunk_size = 2.5\n"])
def test_type_messages_use_the_right_article(tmp_path, text):
    p = tmp_path / "lab.toml"
    p.write_text(text, encoding="utf-8")
    with pytest.raises(ConfigError) as ei:
        load_config(str(p))
        import semgpbd

        semgpbd.create_device("emg", load_config(str(p)))
    assert "a integer" not in str(ei.value) and "an integer" in str(ei.value), str(ei.value)


def test_check_options_type_message_uses_the_right_article():
    from semgpbd.config import check_options

    class Dev:
        def __init__(self, n: int = 1, rate: float = 2.0) -> None:
            pass

    with pytest.raises(ConfigError) as ei:
        check_options(Dev, {"n": "x"}, "devices.x.options", None)
    assert "must be an integer" in str(ei.value), str(ei.value)


def _doc() -> str:
    from pathlib import Path

    return (Path(__file__).resolve().parents[3] / "docs" / "configuration.md").read_text(encoding="utf-8")


def test_every_schema_key_is_in_the_configuration_doc_with_its_range():
    doc = _doc()
    for key in config_schema.KEYS:
        row = f"| `{key.name}` | {key.type} | {config_schema.range_text(key)} |"
        assert row in doc, f"{key.name} missing or stale in docs/configuration.md; run " \
                           "python3 -m semgpbd.config_schema docs/configuration.md"


def test_the_configuration_doc_table_is_the_generated_one():
    doc = _doc()
    table = doc.split(config_schema.DOC_BEGIN, 1)[1].split(config_schema.DOC_END, 1)[0].strip()
    assert table == config_schema.markdown_table(), \
        "docs/configuration.md is stale: python3 -m semgpbd.config_schema docs/configuration.md"


def test_the_readme_links_the_configuration_doc():
    from pathlib import Path

    readme = (Path(__file__).resolve().parents[3] / "README.md").read_text(encoding="utf-8")
    assert "(docs/configuration.md)" in readme


def test_an_undefined_profile_from_the_environment_says_so(monkeypatch, tmp_path):
    monkeypatch.setenv("SEMGPBD_PROFILE", "labb")
    p = tmp_path / "lab.toml"
    p.write_text("[profiles.lab.emg]\nmains_hz = 60\n", encoding="utf-8")
    with pytest.raises(ConfigError) as ei:
        load_config(str(p))
    assert "$SEMGPBD_PROFILE" in str(ei.value) and "did you mean 'lab'" in str(ei.value)


def test_values_of_a_profile_from_the_environment_name_it(monkeypatch, tmp_path):
    monkeypatch.setenv("SEMGPBD_PROFILE", "lab")
    p = tmp_path / "lab.toml"
    p.write_text("[profiles.lab.replay]\nmax_force_n = 500.0\n", encoding="utf-8")
    with pytest.raises(ConfigError) as ei:
        load_config(str(p))
    assert "profile 'lab' ($SEMGPBD_PROFILE)" in str(ei.value)


@pytest.mark.parametrize("path", ["/dev/zero", "/dev/null"])
def test_a_device_node_as_config_is_refused_without_reading_it(path):
    with pytest.raises(ConfigError, match="not a regular file"):
        load_config(path)


def test_a_huge_config_file_is_refused(tmp_path):
    p = tmp_path / "big.toml"
    p.write_bytes(b"# " + b"x" * (2 << 20) + b"\n")
    with pytest.raises(ConfigError, match="too large"):
        load_config(str(p))
