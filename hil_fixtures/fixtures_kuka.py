"""pytest fixtures of the KUKA Sunrise server emulator (loaded by :mod:`hil_fixtures.pytest_plugin`).

- ``kuka_java_server`` / ``make_kuka_java_server(**options)``: the device-side Java server
  (device_side/kuka_sunrise, built once per session; skipped only without ``javac``) with its
  simulated robot, as :class:`hil_fixtures.kuka_sunrise.JavaSunriseServer`.
- ``kuka_sunrise`` / ``make_kuka_sunrise(**options)``: :class:`hil_fixtures.kuka_sunrise.KukaSunriseEmulator`
  on 127.0.0.1 (a free port; ``.port`` / ``.url`` for the backend, ``.inject(...)``,
  ``.drop_connection()``, ``.sim_state()``, ``.apply_hand_force(...)``, ``.gripper_command(...)``,
  ``.scene_report()``, ``.log``), backed by a real-time pybullet iiwa; stopped at teardown.
"""

from __future__ import annotations

import pytest

from hil_fixtures.pytest_plugin import _emulators


@pytest.fixture
def make_kuka_sunrise(request):
    """A factory of started KUKA Sunrise emulators (options as KukaSunriseEmulator's)."""
    from hil_fixtures.kuka_sunrise import KukaSunriseEmulator

    yield from _emulators(request, KukaSunriseEmulator, "kuka sunrise emulator")


@pytest.fixture
def kuka_sunrise(make_kuka_sunrise):
    """A started KUKA Sunrise emulator without a scene (the bare arm), on a free loopback port."""
    return make_kuka_sunrise()


@pytest.fixture(scope="session")
def kuka_java_classes(tmp_path_factory):
    """device_side/kuka_sunrise built once per session (its build.sh into a temporary dir);
    skipped only when no ``javac`` is installed (a failure instead with
    ``SEMGPBD_REQUIRE_DEVICE_TOOLS=1``, as the other device-side programs' tests)."""
    import os
    import shutil

    if shutil.which("javac") is None or shutil.which("java") is None:
        why = "javac/java not found: the device-side KUKA Sunrise server (Java) cannot be built here"
        if os.environ.get("SEMGPBD_REQUIRE_DEVICE_TOOLS") == "1":
            pytest.fail(f"SEMGPBD_REQUIRE_DEVICE_TOOLS=1 but {why}")
        pytest.skip(why)
    from hil_fixtures.kuka_sunrise import build_java_server

    return build_java_server(tmp_path_factory.mktemp("kuka-sunrise-java"))


@pytest.fixture
def make_kuka_java_server(kuka_java_classes):
    """A factory of started device-side Java Sunrise servers (simulated robot), stopped at teardown."""
    from hil_fixtures.kuka_sunrise import JavaSunriseServer

    made = []

    def make(**options):
        srv = JavaSunriseServer(kuka_java_classes, **options).start()
        made.append(srv)
        return srv

    yield make
    for srv in made:
        srv.stop()


@pytest.fixture
def kuka_java_server(make_kuka_java_server):
    """The device-side Java Sunrise server with its simulated robot on a free loopback port."""
    return make_kuka_java_server()
