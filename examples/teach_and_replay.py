"""Teach a program by demonstration and replay it, from a script instead of the CLI.

    python examples/teach_and_replay.py --calibration cal.json --seconds 30 --out prog.json

Teaching (seed 000 §II-A, §II-D): the arm is hand-guided while co-contraction programs the
gripper and the compliance; with simulated devices a virtual operator demonstrates the
wiring task. The program is saved, checked against the replay limits (pre-flight), and
replayed with its programmed compliance (seed 000 eq. 4). Both sessions are journaled beside
the program, ready for `semgpbd report` or `semgpbd export`.
"""

from __future__ import annotations

import argparse
import contextlib
import sys

import semgpbd
from semgpbd.control.modes import ControlGains
from semgpbd.emg.notch_highpass_rms import FilterSpec
from semgpbd.pbd.preflight import preflight
from semgpbd.registry import get_plugin_manager
from semgpbd.runtime.devices import open_session_devices
from semgpbd.runtime.replay import GripperSettings, SafetyLimits, approach, run_replay
from semgpbd.runtime.session import ProgrammingSession, session_parts_from_config
from semgpbd.runtime.teach import TeachSettings, run_teach
from semgpbd.storage.calibration_file import load_calibration
from semgpbd.storage.journal import SessionJournal, journal_path_for
from semgpbd.storage.program_file import load_program, save_program


def teach(cfg, cal, out: str, seconds: float) -> None:
    gains = ControlGains.from_config(cfg.section("control"))
    grip = GripperSettings.from_config(cfg.section("replay"))
    with contextlib.ExitStack() as stack:
        devices, clock = open_session_devices(cfg, ["emg", "vibrotactile", "arm", "gripper", "teleop"], stack=stack)
        emg = devices["emg"]
        session = ProgrammingSession(cal, spec=FilterSpec.from_config(cfg.section("emg"), emg.sample_rate),
                                     vibro=devices.get("vibrotactile"), **session_parts_from_config(cfg))
        operator = get_plugin_manager().hook.semgpbd_make_operator(
            task="wiring", devices=devices, seed=int(cfg.get("session.seed")), feedback=True, options={})
        journal = stack.enter_context(SessionJournal(journal_path_for(out, "teach"), meta={"kind": "teach"}))
        if "gripper" in devices:
            devices["gripper"].move(grip.open_width_m, grip.speed_m_s)
        res = run_teach(arm=devices["arm"], emg=emg, session=session, clock=clock, journal=journal, gains=gains,
                        gripper=devices.get("gripper"), teleop=devices.get("teleop"), operator=operator,
                        settings=TeachSettings(rate_hz=float(cfg.get("session.rate_hz")), max_seconds=seconds),
                        gripper_settings=grip, progress=lambda m: print(f"teach: {m}", file=sys.stderr))
    save_program(res.program, out)
    print(f"taught {res.program.duration:.1f} s; events: {', '.join(e.kind for e in res.events) or 'none'}")


def replay(cfg, path: str) -> bool:
    program = load_program(path)
    gains = ControlGains.from_config(cfg.section("control"))
    limits = SafetyLimits.from_config(cfg.section("replay"))
    grip = GripperSettings.from_config(cfg.section("replay"))
    stiffness = lambda c: gains.gains_for("replay", c)  # noqa: E731
    pre = preflight(program, speed=1.0, limits=limits, gripper=grip, stiffness_for=stiffness)
    if not pre.ok:
        raise pre.error()
    with contextlib.ExitStack() as stack:
        devices, clock = open_session_devices(cfg, ["arm", "gripper"], stack=stack)
        arm, gripper = devices["arm"], devices.get("gripper")
        journal = stack.enter_context(SessionJournal(journal_path_for(path, "replay"), meta={"kind": "replay"}))
        if gripper is not None:
            gripper.move(grip.open_width_m, grip.speed_m_s)
        approach(program, arm, clock, stiffness_for=stiffness, limits=limits)
        res = run_replay(program, arm, gripper, clock, stiffness_for=stiffness, limits=limits,
                         gripper_settings=grip, journal=journal)
    print(f"replayed: completed {res.completed}, peak force {res.peak_force_n:.1f} N")
    return res.completed


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--config", default=None, help="config file (default: every device simulated)")
    ap.add_argument("--calibration", default="semgpbd-calibration.json")
    ap.add_argument("--seconds", type=float, default=60.0, help="longest demonstration")
    ap.add_argument("--out", default="program.json")
    args = ap.parse_args(argv)
    cfg = semgpbd.load_config(args.config)
    teach(cfg, load_calibration(args.calibration), args.out, args.seconds)
    return 0 if replay(cfg, args.out) else 1


if __name__ == "__main__":
    sys.exit(main())
