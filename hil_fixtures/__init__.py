"""Protocol emulators of the real devices, over real transports, with fault injection.

- :mod:`hil_fixtures.coin_serial` — the coin-motor bracelet on a pty pair.
- :mod:`hil_fixtures.hi5_bridge` — the Hi5 glove bridge on a loopback TCP port.
- :mod:`hil_fixtures.pytest_plugin` — pytest fixtures for them (plugin ``semgpbd_hil``).

Each can be started by hand (``python -m hil_fixtures.coin_serial``,
``python -m hil_fixtures.hi5_bridge --port 7020``) so a lab can dry-run its scripts.
"""
