"""Output and input locations checked before work starts (issue 12 item 9)."""

from __future__ import annotations

import os

import pytest

from semgpbd.runtime.input_files import InputFileError, check_input_file
from semgpbd.runtime.output_paths import OutputPathError, check_output_dir, check_output_file


def test_a_file_in_an_existing_directory_is_fine_and_nothing_is_left(tmp_path):
    assert check_output_file(tmp_path / "x.json", "--out") == tmp_path / "x.json"
    assert list(tmp_path.iterdir()) == []  # the write probe is gone


def test_an_existing_file_may_be_replaced(tmp_path):
    (tmp_path / "x.json").write_text("{}")
    check_output_file(tmp_path / "x.json", "--out")


@pytest.mark.parametrize("make, says", [
    (lambda d: d, "is a directory"),
    (lambda d: d / "missing" / "x.json", "does not exist"),
    (lambda d: d / "f.txt" / "x.json", "not a directory"),
    (lambda d: "/proc/x.json", "cannot write in /proc"),
    (lambda d: "", "not a file name"),
])
def test_a_bad_file_location_is_refused(tmp_path, make, says):
    (tmp_path / "f.txt").write_text("x")
    with pytest.raises(OutputPathError, match=says) as ei:
        check_output_file(make(tmp_path), "--out")
    assert str(ei.value).startswith("--out")


def test_a_directory_output_may_be_created_with_its_parents(tmp_path):
    check_output_dir(tmp_path / "a" / "b" / "c", "--out")
    assert list(tmp_path.iterdir()) == []  # checked, not created


@pytest.mark.parametrize("make, says", [
    (lambda d: d / "f.txt", "not a directory"),
    (lambda d: d / "f.txt" / "sub", "is a file"),
    (lambda d: "/proc/x", "cannot write in /proc"),
])
def test_a_bad_directory_location_is_refused(tmp_path, make, says):
    (tmp_path / "f.txt").write_text("x")
    with pytest.raises(OutputPathError, match=says):
        check_output_dir(make(tmp_path), "--out")


def test_input_files_must_be_regular(tmp_path):
    check_input_file(tmp_path / "missing.json", "program")  # the reader says how to make one
    (tmp_path / "p.json").write_text("{}")
    check_input_file(tmp_path / "p.json", "program")
    with pytest.raises(InputFileError, match="is a directory"):
        check_input_file(tmp_path, "program")
    with pytest.raises(InputFileError, match="not a regular file"):
        check_input_file("/dev/zero", "program")
    fifo = tmp_path / "fifo"
    os.mkfifo(fifo)
    with pytest.raises(InputFileError, match="not a regular file"):
        check_input_file(fifo, "calibration")
