"""The ``semgpbd_hil`` pytest plugin as a lab's own suite sees it (entry point ``pytest11``)."""

from __future__ import annotations

# pytester comes from tests/conftest.py


def test_a_lab_suite_gets_the_fixtures_and_the_summary(pytester):
    pytester.makepyfile(test_lab="""
        import time
        import pytest
        from semgpbd.errors import NotConnectedError
        from semgpbd_vibro.coin_serial import CoinSerialVibrotactile
        from semgpbd_vibro.hi5 import Hi5Vibrotactile

        def test_bracelet(coin_bracelet, hil_guard):
            with CoinSerialVibrotactile(url=coin_bracelet.url, timeout=0.3) as motor:
                coin_bracelet.inject("disconnect")
                with pytest.raises(NotConnectedError):
                    hil_guard.call(motor.off, limit_s=1.0)

        def test_glove(hi5_bridge):
            with Hi5Vibrotactile(url=hi5_bridge.url, timeout=0.3) as glove:
                glove.set_intensity(0.5)
            assert hi5_bridge.motor_commands()[0].duty == 0.5

        def test_a_hang_is_caught(hil_guard):
            hil_guard.call(time.sleep, 0.5, limit_s=0.1)

        def test_an_unhandled_exception_is_counted(hil_guard):
            hil_guard.call(dict().__getitem__, "missing", limit_s=1.0)
    """)
    result = pytester.runpytest("-p", "no:cacheprovider")
    result.assert_outcomes(passed=2, failed=2)
    result.stdout.fnmatch_lines(["*a hang*", "*semgpbd HIL fixtures*",
                                 "2 emulator run(s), 1 fault(s) injected, 3 guarded call(s), 1 hang(s), "
                                 "1 unhandled exception(s)"])
