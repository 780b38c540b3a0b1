"""Dynamixel benchmark: one UB Hand bus cycle's packet work (docs/protocols/dynamixel.md) without I/O.

``dynamixel_sync_cycle_us_median``: encode one SYNC_WRITE of 15 goal positions and decode the
15 status packets of 15 READs of present position (the wire bytes prebuilt, fed to the
decoder in one piece as they arrive from a USB adapter). Target ≤ 150 µs.

Baseline, measured in the same run: dynamixel_sdk 4.1 doing the same work through a mock
PortHandler (``GroupSyncWrite.addParam``/``txPacket`` for the goals, ``rxPacket`` once per
status). ``dynamixel_sync_cycle_ratio`` = baseline / ours (> 1: ours is faster).
"""

from __future__ import annotations

import time

import numpy as np

__all__ = ["bench_dynamixel"]

_N = 15
_REPS = 2000


class _MockPort:
    """The PortHandler surface the SDK's protocol-1 handler uses, with no serial port."""

    def __init__(self) -> None:
        self.is_using = False
        self.rx = b""
        self.pos = 0

    def clearPort(self):
        pass

    def writePort(self, packet):
        return len(packet)

    def readPort(self, length):
        out = self.rx[self.pos:self.pos + length]
        self.pos += len(out)
        return out

    def setPacketTimeout(self, packet_length):
        pass

    def setPacketTimeoutMillis(self, msec):
        pass

    def isPacketTimeout(self):
        return self.pos >= len(self.rx)

    def getBaudRate(self):
        return 1_000_000


def bench_dynamixel(*, seed: int = 0, progress=None) -> dict[str, float]:
    """``dynamixel_sync_cycle_us_median`` (+ p99), the SDK baseline and their ratio."""
    from semgpbd_dynamixel import protocol1 as p1

    say = progress or (lambda _m: None)
    say(f"timing a {_N}-servo cycle: SYNC_WRITE of goal positions + {_N} status packets decoded")
    rng = np.random.default_rng(seed)
    ids = list(range(1, _N + 1))
    goals = rng.integers(0, 1024, size=(_REPS, _N))
    positions = rng.integers(0, 1024, size=_N)
    wire = b"".join(p1.encode_status(i, 0, int(p).to_bytes(2, "little")) for i, p in zip(ids, positions))

    ours = np.empty(_REPS)
    dec = p1.StatusDecoder()
    for r in range(_REPS):
        row = goals[r].tolist()
        t0 = time.perf_counter_ns()
        p1.encode_sync_write(30, 2, {i: g.to_bytes(2, "little") for i, g in zip(ids, row)})
        dec.feed(wire)
        got = [p1.decode_value(dec.next_packet().params) for _ in ids]
        ours[r] = time.perf_counter_ns() - t0
    assert got == positions.tolist()
    out = {"dynamixel_sync_cycle_us_median": float(np.median(ours) / 1e3),
           "dynamixel_sync_cycle_us_p99": float(np.percentile(ours, 99) / 1e3)}
    try:
        import dynamixel_sdk as dxl
    except ImportError:  # the baseline is optional: dynamixel-sdk is a test dependency
        say("dynamixel_sdk not installed: no baseline")
        return out
    say("timing the same work with dynamixel_sdk 4.1 (mock port)")
    ph = dxl.PacketHandler(1.0)
    port = _MockPort()
    base = np.empty(_REPS)
    for r in range(_REPS):
        row = goals[r].tolist()
        t0 = time.perf_counter_ns()
        group = dxl.GroupSyncWrite(port, ph, 30, 2)
        for i, g in zip(ids, row):
            group.addParam(i, [dxl.DXL_LOBYTE(g), dxl.DXL_HIBYTE(g)])
        group.txPacket()
        port.rx, port.pos = wire, 0
        got = []
        for _ in ids:
            pkt, result = ph.rxPacket(port)
            got.append(dxl.DXL_MAKEWORD(pkt[5], pkt[6]))
        base[r] = time.perf_counter_ns() - t0
    assert got == positions.tolist()
    out["dynamixel_sync_cycle_sdk_us_median"] = float(np.median(base) / 1e3)
    out["dynamixel_sync_cycle_ratio"] = out["dynamixel_sync_cycle_sdk_us_median"] / out["dynamixel_sync_cycle_us_median"]
    return out


if __name__ == "__main__":
    import json

    print(json.dumps(bench_dynamixel(progress=print), indent=2))
