"""Calibrate the configured armband and watch the co-contraction level (CC) for a while.

    python examples/calibrate_and_watch_cc.py --out cal.json --seconds 10 [--config lab.toml]

With no config every device is simulated: a scripted subject performs the calibration
protocol (relax, flex, extend, co-contract), then the stream is watched. With a real armband
follow the prompts. The calibration is the NMF of seed 002 §2.3 and CC the estimate of
seed 000 eq. 8 / seed 002 eq. 9; the printed bar is CC in [0, 1] with tau_CC marked by '|'.
"""

from __future__ import annotations

import argparse
import sys

import semgpbd
from semgpbd.emg.calibration import CalibrationSettings
from semgpbd.emg.notch_highpass_rms import FilterSpec
from semgpbd.emg.protocol import CalibrationProtocol
from semgpbd.programming.fsm import Event
from semgpbd.runtime.calibrate import calibrate_source
from semgpbd.runtime.monitor import monitor_stream
from semgpbd.storage.calibration_file import save_calibration


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--config", default=None, help="config file (default: every device simulated)")
    ap.add_argument("--out", default="semgpbd-calibration.json", help="calibration file to write")
    ap.add_argument("--seconds", type=float, default=10.0, help="how long to watch CC")
    args = ap.parse_args(argv)

    cfg = semgpbd.load_config(args.config)
    tau = float(cfg.get("programming.tau_cc"))
    protocol = CalibrationProtocol.from_config(cfg.section("calibration"))
    settings = CalibrationSettings.from_config(cfg.section("calibration"), cfg.section("estimator"),
                                               int(cfg.get("session.seed")))
    sim = cfg.device("emg")[1] == "sim"
    with semgpbd.open_device("emg", cfg, **({"script": "calibration"} if sim else {})) as emg:
        spec = FilterSpec.from_config(cfg.section("emg"), emg.sample_rate)
        cal, _ = calibrate_source(emg, protocol=protocol, spec=spec, settings=settings,
                                  on_phase=lambda ph, i, n: print(f"[{i + 1}/{n}] {ph.prompt()}", file=sys.stderr))
    save_calibration(cal, args.out, created="example", source={"backend": "/".join(cfg.device("emg")[:2])})
    print(f"calibration written to {args.out} (VAF {cal.vaf:.3f})")

    with semgpbd.open_device("emg", cfg, **({"script": "programming"} if sim else {})) as emg:
        for item in monitor_stream(emg, cal, seconds=args.seconds, report_hz=5.0):
            if isinstance(item, Event):
                print(f"t {item.t:6.2f} s  event {item.kind}")
                continue
            width = 40
            bar = ["#" if k < round(item.cc * width) else " " for k in range(width)]
            bar[min(width - 1, round(tau * width))] = "|"
            print(f"t {item.t:6.2f} s  CC [{''.join(bar)}] {item.cc:4.2f}  closure {item.closure:+5.2f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
