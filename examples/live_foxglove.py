"""Watch a programming session live in Foxglove: CC with tau_CC, the envelopes, the FSM's
events and state, served on loopback through the Foxglove SDK's WebSocket server.

    python examples/live_foxglove.py --calibration cal.json --seconds 60 [--foxglove 8765]

In Foxglove: Open connection -> Foxglove WebSocket -> ws://localhost:8765. The channels are
those of `semgpbd export --to mcap` (docs/export.md), so a layout made on an exported
session works live. `--foxglove 0.0.0.0:8765` serves other hosts too (only when asked).
"""

from __future__ import annotations

import argparse
import sys

import semgpbd
from semgpbd.emg.notch_highpass_rms import FilterSpec
from semgpbd.export.live import FoxgloveLive
from semgpbd.runtime.session import ProgrammingSession, session_parts_from_config
from semgpbd.storage.calibration_file import load_calibration


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--config", default=None, help="config file (default: every device simulated)")
    ap.add_argument("--calibration", default="semgpbd-calibration.json")
    ap.add_argument("--seconds", type=float, default=60.0, help="seconds of samples to serve")
    ap.add_argument("--foxglove", default="8765", metavar="[HOST:]PORT", help="where to serve (loopback by default)")
    args = ap.parse_args(argv)

    cfg = semgpbd.load_config(args.config)
    cal = load_calibration(args.calibration)
    sim = cfg.device("emg")[1] == "sim"
    # a simulated armband streams in real time here, as a person watching expects
    with semgpbd.open_device("emg", cfg, **({"script": "programming", "realtime": True} if sim else {})) as emg, \
            FoxgloveLive(args.foxglove, emg_channels=emg.channels, tau_cc=float(cfg.get("programming.tau_cc"))) as live:
        print(f"serving on ws://{live.host}:{live.port} for {args.seconds:g} s", flush=True)
        session = ProgrammingSession(cal, spec=FilterSpec.from_config(cfg.section("emg"), emg.sample_rate),
                                     **session_parts_from_config(cfg))
        emg.start()
        t0 = None
        events = 0
        while True:
            chunk = emg.read(timeout=1.0)
            if not chunk.data.shape[0]:
                continue
            t0 = chunk.t[0] if t0 is None else t0
            res = session.process(chunk.t, chunk.data)
            live.on_raw(t0, chunk.t, chunk.data)
            live.on_tick(t0, res)
            for e in res.events:
                events += 1
                print(f"t {e.t - t0:6.2f} s  {e.kind}", flush=True)
            if chunk.t[-1] - t0 >= args.seconds:
                break
    print(f"served {sum(live.last_counts.values())} messages ({live.last_counts['/cc']} CC), {events} events")
    return 0


if __name__ == "__main__":
    sys.exit(main())
