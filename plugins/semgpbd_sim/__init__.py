"""Simulated backends: synthetic sEMG (motor-unit model) and a recording vibration motor.

Registered through the ``semgpbd`` entry-point group like any third-party plugin.
"""

from semgpbd.hookspecs import hookimpl


@hookimpl
def semgpbd_register_backends(registry) -> None:
    registry.add("emg", "sim", "semgpbd_sim.emg_source:SimEmgSource",
                 description="synthetic forearm sEMG: motor-unit pools, IPFM firing, 8 bipolar electrodes")
    registry.add("vibrotactile", "sim", "semgpbd_sim.vibrotactile:SimVibrotactile",
                 description="records every pulse and intensity command with timestamps")
