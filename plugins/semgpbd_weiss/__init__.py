"""Weiss Robotics WSG 50 gripper over TCP (gripper/wsg50).

- ``gripper/wsg50`` — :class:`semgpbd_weiss.wsg50.Wsg50Gripper`, protocol in
  :mod:`semgpbd_weiss.wsg50_protocol` (docs/protocols/wsg50.md); emulator :mod:`hil_fixtures.wsg50`.

Registered through the ``semgpbd`` entry-point group like any third-party plugin; the
classes are imported only when a backend is opened.
"""

from semgpbd.hookspecs import hookimpl


@hookimpl
def semgpbd_register_backends(registry) -> None:
    registry.add("gripper", "wsg50", "semgpbd_weiss.wsg50:Wsg50Gripper",
                 description="Weiss/Schunk WSG 50 over TCP (port 1000): binary frames with CRC16, "
                             "two-stage motion replies, automatic updates, FAST STOP")
