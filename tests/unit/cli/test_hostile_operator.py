"""The hostile operator (issue 12 "Done when"): every command, run with every bad input of
ONE table, must end with its documented exit code (2: usage, config or input error), exactly
one line on stderr naming the problem, no traceback, nothing written or half-written where
it was run, and no device opened (so none moved). All simulated, in-process through
``semgpbd.cli.main`` with ``-q`` (progress off: the one stderr line is the error); a few
cases that need a real process (a closed pipe, the console script) run as subprocesses.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from dataclasses import dataclass
from pathlib import Path

import pytest

import semgpbd
from semgpbd.cli import main
from semgpbd.storage.calibration_file import save_calibration
from semgpbd.storage.program_file import save_program


# -- the inputs the rows refer to ({name} placeholders, made in a fresh directory per row) ---
def _make_inputs(d: Path, calibration, program) -> dict[str, str]:
    (d / "adir").mkdir()
    (d / "empty.json").write_bytes(b"")
    (d / "empty.toml").write_bytes(b"")
    (d / "binary.toml").write_bytes(bytes(range(256)))
    (d / "latin1.toml").write_bytes("# café\n[emg]\nmains_hz = 60\n".encode("latin-1"))
    (d / "nan.toml").write_text("[replay]\nmax_force_n = nan\n", encoding="utf-8")
    (d / "typo.toml").write_text("[replay]\nmax_forse_n = 10.0\n", encoding="utf-8")
    (d / "badtype.toml").write_text("[calibration]\ncycles = \"two\"\n", encoding="utf-8")
    (d / "profile.toml").write_text("[profiles.careful.replay]\nmax_force_n = -1.0\n", encoding="utf-8")
    (d / "notoml.toml").write_text("[replay\nspeed = 1\n", encoding="utf-8")
    (d / "text.json").write_text("not json at all", encoding="utf-8")
    save_calibration(calibration(6), d / "cal6.json")   # the sim armband has 8 channels
    save_calibration(calibration(8), d / "cal8.json")   # fits it at 1000 Hz
    save_program(program(), d / "p.json")
    return {"tmp": str(d), "adir": str(d / "adir"), "empty": str(d / "empty.json"),
            "empty_toml": str(d / "empty.toml"), "binary": str(d / "binary.toml"),
            "latin1": str(d / "latin1.toml"), "nan_toml": str(d / "nan.toml"),
            "typo": str(d / "typo.toml"), "badtype": str(d / "badtype.toml"),
            "profile": str(d / "profile.toml"), "notoml": str(d / "notoml.toml"),
            "text": str(d / "text.json"), "cal6": str(d / "cal6.json"), "cal8": str(d / "cal8.json"),
            "prog": str(d / "p.json"), "missing": str(d / "missing" / "x.json")}


# -- the table ------------------------------------------------------------------------------
@dataclass(frozen=True)
class Row:
    argv: tuple[str, ...]
    says: str          # a piece of the one stderr line
    code: int = 2


# each command, with the arguments that take it to its work (before any bad input)
COMMANDS = {
    "devices": ("devices",), "calibrate": ("calibrate", "--out", "{tmp}/c.json"),
    "monitor": ("monitor", "--calibration", "{cal8}", "--seconds", "0.2"),
    "stream": ("stream", "--seconds", "0.1"), "demo": ("demo", "cc-sim", "--out", "{tmp}/demo"),
    "teach": ("teach", "--out", "{tmp}/t.json", "--calibration", "{cal8}", "--max-seconds", "1"),
    "replay": ("replay", "{prog}", "--journal", "{tmp}/r.journal"),
    "report": ("report", "{tmp}", "--out", "{tmp}/rep"), "bench": ("bench", "--quick"),
    "program": ("program", "--from-journal", "{tmp}/x.teach.journal", "--out", "{tmp}/p2.json"),
    "config": ("config",),
    "export": ("export", "{tmp}/x.teach.journal", "--to", "csv"),
}

# bad configuration, the same for every command (issue 12 items 1, 2, 3, 7 and more)
BAD_CONFIG: dict[str, tuple[tuple[str, ...], str]] = {
    "missing config before the command": (("--config", "{tmp}/nonexistent.toml"), "does not exist"),
    "config is a directory": (("--config", "{adir}"), "is a directory"),
    "config is binary": (("--config", "{binary}"), "not UTF-8"),
    "config is /dev/zero": (("--config", "/dev/zero"), "not a regular file"),
    "config is Latin-1": (("--config", "{latin1}"), "not UTF-8"),
    "config is not TOML": (("--config", "{notoml}"), "not valid TOML"),
    "config nan limit": (("--config", "{nan_toml}"), "replay.max_force_n"),
    "config unknown key": (("--config", "{typo}"), "did you mean 'replay.max_force_n'"),
    "config wrong type": (("--config", "{badtype}"), "calibration.cycles"),
    "profile negative limit": (("--config", "{profile}", "--profile", "careful"), "profile 'careful'"),
    "unknown profile": (("--config", "{profile}", "--profile", "carefull"), "did you mean 'careful'"),
    "two different configs": (("--config", "{empty_toml}", "{cmd}", "--config", "{typo}"),
                              "before and after"),
    "set without =": (("--set", "emg.mains_hz"), "KEY=VALUE"),
    "set a value over two lines": (("--set", "replay.max_force_n=5\nx = 1"), "one line"),
    "set an empty key part": (("--set", "replay..max_force_n=5"), "KEY=VALUE"),
    "set unknown key": (("--set", "emg.mains_hzz=60"), "did you mean"),
    "set a section to a value": (("--set", "emg=5"), "must be a table"),
    "mains 0": (("--set", "emg.mains_hz=0"), "emg.mains_hz"),
    "mains nan": (("--set", "emg.mains_hz=nan"), "emg.mains_hz"),
    "mains -50": (("--set", "emg.mains_hz=-50"), "emg.mains_hz"),
    "highpass 600": (("--set", "emg.highpass_hz=600"), "emg.highpass_hz"),
    "cycles 0": (("--set", "calibration.cycles=0"), "calibration.cycles"),
    "cycles 2.5": (("--set", "calibration.cycles=2.5"), "an integer"),
    "rate 0": (("--set", "session.rate_hz=0"), "session.rate_hz"),
    "seed -1": (("--set", "session.seed=-1"), "session.seed"),
    "stiff of 2": (("--set", "control.stiff=[1,2]"), "control.stiff"),
    "stiff with nan": (("--set", "control.stiff=[1,1,1,1,1,nan]"), "control.stiff"),
    "stiff as a word": (("--set", "control.stiff=soft"), "control.stiff"),
    "workspace of 2": (("--set", "replay.workspace_min=[0,0]"), "replay.workspace_min"),
    "workspace min above max": (("--set", "replay.workspace_min=[0,0,2]"), "below replay.workspace_max"),
    "short pulse -1": (("--set", "feedback.short_s=-1"), "feedback.short_s"),
    "mode typo from set": (("--set", "programming.mode=fssm"), "from --set"),
    "force nan": (("--set", "replay.max_force_n=nan"), "replay.max_force_n"),
    "force -5": (("--set", "replay.max_force_n=-5"), "replay.max_force_n"),
    "force inf": (("--set", "replay.max_force_n=inf"), "replay.max_force_n"),
    "speed limit nan": (("--set", "replay.max_speed_m_s=nan"), "replay.max_speed_m_s"),
    "replay speed 0": (("--set", "replay.speed=0"), "replay.speed"),
    "mode timeout inf": (("--set", "programming.mode_timeout_s=inf"), "programming.mode_timeout_s"),
    "grasp force huge": (("--set", "replay.force_n=1e9"), "replay.force_n"),
    "sim rate nan": (("--set", "devices.emg.options.sample_rate=nan"), "devices.emg.options.sample_rate"),
}

# bad inputs of one command (issue 12 items 8, 9, 10, 11 and more)
BAD_COMMAND: dict[str, Row] = {
    # item 9: output paths, checked before work starts
    "calibrate out is a directory": Row(("calibrate", "--out", "{adir}"), "is a directory"),
    "calibrate out in /proc": Row(("calibrate", "--out", "/proc/x.json"), "cannot write in /proc"),
    "calibrate out missing parent": Row(("calibrate", "--out", "{missing}"), "does not exist"),
    "report out is a file": Row(("report", "{tmp}", "--out", "{prog}"), "not a directory"),
    "report out in /proc": Row(("report", "{tmp}", "--out", "/proc/x"), "cannot write in /proc"),
    "demo out is a file": Row(("demo", "cc-sim", "--out", "{prog}"), "not a directory"),
    "demo out in /proc": Row(("demo", "cc-sim", "--out", "/proc/x"), "cannot write in /proc"),
    "teach out is a directory": Row(("teach", "--out", "{adir}", "--calibration", "{cal8}"), "is a directory"),
    "teach out in /proc": Row(("teach", "--out", "/proc/x.json", "--calibration", "{cal8}"), "/proc"),
    "teach out missing parent": Row(("teach", "--out", "{missing}", "--calibration", "{cal8}"), "does not exist"),
    "teach journal is a directory": Row(("teach", "--out", "{tmp}/t.json", "--journal", "{adir}",
                                         "--calibration", "{cal8}"), "--journal"),
    "replay journal is a directory": Row(("replay", "{prog}", "--journal", "{adir}"), "is a directory"),
    "replay journal in /proc": Row(("replay", "{prog}", "--journal", "/proc/x.journal"), "/proc"),
    # item 10: --displace-mm in the parser, in mm
    "displace nan": Row(("replay", "{prog}", "--displace-mm", "nan,0"), "mm"),
    "displace inf": Row(("replay", "{prog}", "--displace-mm", "0,inf"), "mm"),
    "displace 25": Row(("replay", "{prog}", "--displace-mm", "25,0"), "[-20, 20]"),
    "displace one number": Row(("replay", "{prog}", "--displace-mm", "5"), "DX,DY"),
    "displace words": Row(("replay", "{prog}", "--displace-mm", "a,b"), "DX,DY"),
    "replay speed option 0": Row(("replay", "{prog}", "--speed", "0"), "--speed"),
    "replay speed option nan": Row(("replay", "{prog}", "--speed", "nan"), "--speed"),
    # item 8: a calibration that does not fit the armband, before any device opens
    "monitor calibration of 6 channels": Row(("monitor", "--calibration", "{cal6}"), "6 channels"),
    "monitor calibration at another rate": Row(("monitor", "--calibration", "{cal8}", "--set",
                                                "devices.emg.options.sample_rate=500"), "500 Hz"),
    "stream calibration of 6 channels": Row(("stream", "--seconds", "0.1", "--calibration", "{cal6}"),
                                            "6 channels"),
    "teach calibration of 6 channels": Row(("teach", "--out", "{tmp}/t.json", "--calibration", "{cal6}"),
                                           "6 channels"),
    "teach calibration at another rate": Row(("teach", "--out", "{tmp}/t.json", "--calibration", "{cal8}",
                                              "--set", "devices.emg.options.sample_rate=500"), "500 Hz"),
    # backend options the constructor would refuse, found before the first device opens
    "calibrate sim option typo": Row(("calibrate", "--out", "{tmp}/c.json", "--set",
                                      "devices.emg.options.smaple_rate=1"), "did you mean"),
    "monitor vibration option typo": Row(("monitor", "--calibration", "{cal8}", "--set",
                                          "devices.vibrotactile.options.bogus=1"), "from --set"),
    "teach arm option typo": Row(("teach", "--out", "{tmp}/t.json", "--calibration", "{cal8}", "--set",
                                  "devices.arm.options.bogus=1"), "devices.arm.options.bogus"),
    "replay gripper option typo": Row(("replay", "{prog}", "--set", "devices.gripper.options.bogus=1"),
                                      "devices.gripper.options.bogus"),
    "config checks the options too": Row(("config", "--set", "devices.emg.options.chunk_size=\"ten\""),
                                         "chunk_size"),
    # bad files where a file is read
    "replay program missing": Row(("replay", "{missing}"), "does not exist"),
    "replay program empty": Row(("replay", "{empty}", "--journal", "{tmp}/r.journal"), "not valid JSON"),
    "replay program not json": Row(("replay", "{text}", "--journal", "{tmp}/r.journal"), "not valid JSON"),
    "replay program is a calibration": Row(("replay", "{cal8}", "--journal", "{tmp}/r.journal"), "{cal8}"),
    "monitor calibration missing": Row(("monitor", "--calibration", "{missing}"), "does not exist"),
    "monitor calibration empty": Row(("monitor", "--calibration", "{empty}"), "not valid JSON"),
    "monitor calibration is a directory": Row(("monitor", "--calibration", "{adir}"), "{adir}"),
    "monitor calibration is /dev/zero": Row(("monitor", "--calibration", "/dev/zero"), "not a regular file"),
    "teach calibration is /dev/zero": Row(("teach", "--out", "{tmp}/t.json", "--calibration", "/dev/zero"),
                                          "not a regular file"),
    "replay program is /dev/zero": Row(("replay", "/dev/zero", "--journal", "{tmp}/r.journal"),
                                       "not a regular file"),
    "replay program is a directory": Row(("replay", "{adir}", "--journal", "{tmp}/r.journal"), "directory"),
    "report of an empty file": Row(("report", "{empty}", "--out", "{tmp}/rep"), "{empty}"),
    "report of nothing there": Row(("report", "{missing}", "--out", "{tmp}/rep"), "does not exist"),
    # item 11 and other usage errors
    "devices with an unregistered backend": Row(("devices", "--set", "devices.arm.backend=sim-iiwaa"),
                                                "not registered"),
    "teach without an arm role": Row(("teach", "--out", "{tmp}/t.json", "--calibration", "{cal8}",
                                      "--set", "devices.arm.backend=nope"), "nope"),
    "stream seconds 0": Row(("stream", "--seconds", "0"), "--seconds"),
    "stream seconds nan": Row(("stream", "--seconds", "nan"), "--seconds"),
    "monitor rate words": Row(("monitor", "--rate", "fast"), "--rate"),
    "demo seed -1": Row(("demo", "cc-sim", "--seed", "-1"), "--seed"),
    "demo unknown": Row(("demo", "wiringg"), "invalid choice"),
    "unknown command": Row(("devicse",), "invalid choice"),
    "no command": Row((), "required"),
    "explain an unknown key": Row(("config", "--explain", "replay.max_forse_n"), "did you mean"),
    "set a key twice as value and table": Row(("devices", "--set", "emg=1", "--set", "emg.mains_hz=60"),
                                              "--set"),
}


def _rows() -> list[tuple[str, Row]]:
    out = []
    for cname, cargv in COMMANDS.items():
        for bname, (bargv, says) in BAD_CONFIG.items():
            if "{cmd}" in bargv:
                i = bargv.index("{cmd}")
                argv = (*bargv[:i], *cargv, *bargv[i + 1:])
            else:
                argv = (*bargv, *cargv)
            out.append((f"{cname}: {bname}", Row(argv, says)))
    out += list(BAD_COMMAND.items())
    return out


ROWS = _rows()


def _tree(d: Path) -> dict[str, tuple[int, int]]:
    return {str(p.relative_to(d)): (p.stat().st_size, p.stat().st_mtime_ns)
            for p in sorted(d.rglob("*")) if p.is_file()}


@pytest.fixture
def opened(monkeypatch):
    """Every device opened through semgpbd.open_device (the sessions' only way in)."""
    calls: list[str] = []
    real = semgpbd.open_device

    def spy(role, *a, **kw):
        calls.append(role)
        return real(role, *a, **kw)

    monkeypatch.setattr(semgpbd, "open_device", spy)
    return calls


@pytest.mark.parametrize("name,row", ROWS, ids=[n for n, _ in ROWS])
def test_a_bad_input_is_one_line_exit_2_nothing_written_nothing_moved(name, row, tmp_path, monkeypatch,
                                                                       capsys, opened, make_calibration,
                                                                       make_program):
    monkeypatch.delenv("SEMGPBD_CONFIG", raising=False)
    monkeypatch.delenv("SEMGPBD_PROFILE", raising=False)
    monkeypatch.chdir(tmp_path)
    inputs = _make_inputs(tmp_path, make_calibration, make_program)
    argv = [a.format(**inputs) for a in ("-q", *row.argv)] if row.argv else []
    before = _tree(tmp_path)
    code = main(argv)
    cap = capsys.readouterr()
    lines = cap.err.splitlines()
    assert code == row.code, (argv, cap.err)
    assert len(lines) == 1, (argv, cap.err)
    assert "Traceback" not in cap.err and "error" in lines[0]
    assert row.says.format(**inputs) in lines[0], (argv, lines[0])
    assert _tree(tmp_path) == before, "something was written"
    assert not Path("/proc/x.json").exists() and not Path("/proc/x").exists()
    assert opened == [], f"devices opened: {opened}"


def test_json_mode_prints_the_error_as_json_and_one_stderr_line(tmp_path, capsys):
    assert main(["--json", "devices", "--set", "replay.max_force_n=nan"]) == 2
    cap = capsys.readouterr()
    doc = json.loads(cap.out)
    assert doc["error"]["type"] == "ConfigError" and "replay.max_force_n" in doc["error"]["message"]
    assert len(cap.err.splitlines()) == 1


# -- a few that need a real process -----------------------------------------------------------
def _semgpbd(*argv: str, cwd: Path, **kw) -> subprocess.Popen:
    env = {**os.environ, "MPLBACKEND": "Agg"}
    env.pop("SEMGPBD_CONFIG", None)
    return subprocess.Popen([sys.executable, "-m", "semgpbd.cli", *argv], cwd=cwd, env=env,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, **kw)


def test_a_closed_stdout_pipe_is_not_a_traceback(tmp_path):
    """`semgpbd devices | head` with the reader gone before the table is written (item 11)."""
    p = _semgpbd("devices", cwd=tmp_path)
    p.stdout.close()  # nobody reads: every write is EPIPE
    err = p.stderr.read().decode()
    assert p.wait(timeout=60) == 141
    assert "Traceback" not in err and "BrokenPipe" not in err and "Exception ignored" not in err, err


def test_a_binary_config_through_the_console_script_is_one_line(tmp_path):
    (tmp_path / "b.toml").write_bytes(bytes(range(256)))
    p = _semgpbd("--config", "b.toml", "replay", "p.json", cwd=tmp_path)
    out, err = p.communicate(timeout=60)
    assert p.returncode == 2 and err.decode().count("\n") == 1 and b"Traceback" not in err, err
    assert sorted(x.name for x in tmp_path.iterdir()) == ["b.toml"]
