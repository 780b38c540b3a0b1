"""The suite-wide leaked-device check of tests/conftest.py, run on small inner test files."""

from __future__ import annotations

from pathlib import Path

import pytest

from semgpbd.drivers.device import open_devices

CONFTEST = (Path(__file__).parents[2] / "conftest.py").read_text(encoding="utf-8")

DEVICE = '''
import pytest
from semgpbd.drivers import Vibrotactile

class Leaky(Vibrotactile):
    backend = "leaky"
    def _open(self): pass
    def _close(self): pass
    def _play(self, pattern, timeout): pass
    def _set_intensity(self, intensity, timeout): pass

KEEP = []  # strong references, so the device cannot be garbage-collected (and closed) early
'''


@pytest.fixture
def run(pytester, monkeypatch):
    monkeypatch.setenv("PYTEST_DISABLE_PLUGIN_AUTOLOAD", "1")  # hypothesis, benchmark: not needed
    pytester.makeconftest(CONFTEST.replace('pytest_plugins = ("pytester",)', ""))

    def _run(body: str):
        pytester.makepyfile(test_inner=DEVICE + body)
        result = pytester.runpytest_inprocess("-p", "no:cacheprovider")
        assert not open_devices(), "the inner run left a device open"
        return result
    return _run


def test_a_leaked_device_fails_the_test_and_is_closed(run):
    result = run('''
def test_leaks():
    d = Leaky(); d.open(); KEEP.append(d)

def test_after():
    assert not KEEP[0].is_open  # the check closed it
''')
    result.assert_outcomes(passed=2, errors=1)
    result.stdout.fnmatch_lines(["*test left 1 device(s) open: <Leaky vibrotactile/leaky open>*"])


def test_a_closed_device_passes(run):
    result = run('''
def test_closes():
    with Leaky() as d:
        KEEP.append(d)
''')
    result.assert_outcomes(passed=1)


def test_the_marker_allows_a_device_left_open(run):
    result = run('''
@pytest.mark.allow_open_devices
def test_keeps_it_open():
    d = Leaky(); d.open(); KEEP.append(d)

def teardown_module():
    KEEP[0].close()
''')
    result.assert_outcomes(passed=1)


def test_devices_of_wider_scoped_fixtures_are_not_leaks(run):
    result = run('''
@pytest.fixture(scope="module")
def shared():
    with Leaky() as d:
        yield d

def test_one(shared):
    assert shared.is_open

def test_two(shared):
    assert shared.is_open
''')
    result.assert_outcomes(passed=2)
