"""Drive a Weiss/Schunk WSG 50 gripper and read its state.

    python examples/wsg50_gripper.py --url tcp://192.168.1.20:1000

Homes the fingers, opens to 60 mm, grasps whatever is between the jaws at 20 N, prints the
state (width, speed, force, grasp state) after each step, and releases. Dry-run it against
the emulator: `python -m hil_fixtures.wsg50` prints the URL to pass (docs/drivers/wsg50.md).
Widths are in m, speeds in m/s, forces in N, as everywhere in semgpbd.
"""

from __future__ import annotations

import argparse
import sys

import semgpbd


def show(step: str, st) -> None:
    print(f"{step:<8} width {st.width * 1000:6.1f} mm  speed {st.speed * 1000:6.1f} mm/s  "
          f"force {st.force:5.1f} N  {st.grasp.name}")


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--url", required=True, help="tcp://HOST:PORT of the gripper (factory: tcp://192.168.1.20:1000)")
    ap.add_argument("--force", type=float, default=20.0, help="grasp force, N")
    args = ap.parse_args(argv)

    cfg = semgpbd.default_config().with_overrides(
        {"devices": {"gripper": {"backend": "wsg50", "options": {"url": args.url}}}}, source="example")
    with semgpbd.open_device("gripper", cfg) as g:
        lim = g.limits
        print(f"{g.info.model}: width up to {lim.max_width * 1000:.0f} mm, force up to {lim.max_force:.0f} N")
        g.home()
        show("homed", g.state())
        g.move(0.060, 0.1)
        show("open", g.state())
        show("grasped", g.grasp(0.0, 0.05, min(args.force, lim.max_force)))
        g.release(0.060, 0.1)
        show("released", g.state())
    return 0


if __name__ == "__main__":
    sys.exit(main())
