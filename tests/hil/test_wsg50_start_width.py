"""The WSG 50 emulator's start width (``width_mm`` / ``--width-mm``, added with the
unreferenced start) must be a finite width inside the stroke: a NaN, negative or too wide
start is refused when the emulator is built (and by the command line as a usage error),
never served as jaws at NaN or beyond the end stop."""

from __future__ import annotations

import math

import pytest

from hil_fixtures.wsg50 import DEFAULT_LIMITS, Wsg50Emulator, main


@pytest.mark.parametrize("width", [math.nan, math.inf, -1.0, DEFAULT_LIMITS.stroke + 1.0])
@pytest.mark.parametrize("referenced", [True, False])
def test_a_start_width_outside_the_stroke_is_refused(width, referenced):
    with pytest.raises(ValueError, match="width_mm"):
        Wsg50Emulator(width_mm=width, referenced=referenced)


@pytest.mark.parametrize("width", [0.0, 12.5, DEFAULT_LIMITS.stroke])
def test_a_start_width_inside_the_stroke_is_where_the_jaws_are(width):
    emu = Wsg50Emulator(width_mm=width, referenced=False)
    assert emu._initial_width == width


@pytest.mark.parametrize("arg", ["nan", "-3", "1000"])
def test_the_command_line_refuses_a_bad_start_width_as_a_usage_error(arg, capsys):
    with pytest.raises(SystemExit) as exc:
        main(["--port", "0", "--width-mm", arg])
    assert exc.value.code == 2
    assert "--width-mm" in capsys.readouterr().err
