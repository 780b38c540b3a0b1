"""Stream the configured armband to a CSV file with the CC-level and hand closure per sample.

    python examples/stream_emg_to_csv.py --calibration cal.json --seconds 5 --out emg.csv

Columns: t_s (the armband's sample clock), one raw column per channel in V, cc and closure
from the calibrated estimator (filters, NMF drives, seed 000 eq. 8, seed 002 eqs. 9-10). The
file is written under a temporary name and renamed when complete. Make the calibration
with examples/calibrate_and_watch_cc.py or `semgpbd calibrate`.
"""

from __future__ import annotations

import argparse
import csv
import os
import sys

import semgpbd
from semgpbd.emg.estimator import EmgPipeline
from semgpbd.emg.notch_highpass_rms import FilterSpec
from semgpbd.storage.calibration_file import load_calibration


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--config", default=None, help="config file (default: every device simulated)")
    ap.add_argument("--calibration", default="semgpbd-calibration.json")
    ap.add_argument("--seconds", type=float, default=5.0, help="seconds of samples to record")
    ap.add_argument("--out", default="emg.csv")
    args = ap.parse_args(argv)

    cfg = semgpbd.load_config(args.config)
    cal = load_calibration(args.calibration)
    sim = cfg.device("emg")[1] == "sim"
    tmp = f"{args.out}.partial"
    rows = 0
    try:
        with semgpbd.open_device("emg", cfg, **({"script": "programming"} if sim else {})) as emg, \
                open(tmp, "w", newline="") as fh:
            pipe = EmgPipeline(cal, FilterSpec.from_config(cfg.section("emg"), emg.sample_rate))
            w = csv.writer(fh)
            w.writerow(["t_s"] + [f"emg{i}_V" for i in range(emg.channels)] + ["cc", "closure"])
            emg.start()
            t_end = None
            while True:
                chunk = emg.read(timeout=1.0)
                if chunk.data.shape[0] == 0:
                    continue
                t_end = chunk.t[0] + args.seconds if t_end is None else t_end
                _, est = pipe.update(chunk.data)
                for k in range(chunk.data.shape[0]):
                    w.writerow([repr(float(chunk.t[k]))] + [format(float(v), ".9g") for v in chunk.data[k]]
                               + [repr(float(est.cc[k])), repr(float(est.closure[k]))])
                    rows += 1
                if chunk.t[-1] >= t_end:
                    break
        os.replace(tmp, args.out)
    finally:
        if os.path.exists(tmp):
            os.unlink(tmp)
    print(f"{rows} samples written to {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
