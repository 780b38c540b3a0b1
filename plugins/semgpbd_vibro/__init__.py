"""Real vibration-motor backends: the coin-motor bracelet (serial) and the Hi5 glove (TCP bridge).

- ``vibrotactile/coin-serial`` — :class:`semgpbd_vibro.coin_serial.CoinSerialVibrotactile`,
  protocol in :mod:`semgpbd_vibro.coin_protocol`; emulator :mod:`hil_fixtures.coin_serial`.
- ``vibrotactile/hi5`` — :class:`semgpbd_vibro.hi5.Hi5Vibrotactile`, bridge protocol in
  :mod:`semgpbd_vibro.hi5_protocol`; emulator :mod:`hil_fixtures.hi5_bridge`.

Registered through the ``semgpbd`` entry-point group like any third-party plugin; the
classes are imported only when a backend is opened.
"""

from semgpbd.hookspecs import hookimpl


@hookimpl
def semgpbd_register_backends(registry) -> None:
    registry.add("vibrotactile", "coin-serial", "semgpbd_vibro.coin_serial:CoinSerialVibrotactile",
                 requires=("serial",),
                 description="coin-motor bracelet (seeds 000/001), binary CRC-8 frames over serial")
    registry.add("vibrotactile", "hi5", "semgpbd_vibro.hi5:Hi5Vibrotactile",
                 description="Noitom Hi5 glove motor via a JSON-lines TCP bridge, <= 1 command/s")
