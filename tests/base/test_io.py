"""The process's streams: the one silencer catches solver chatter at both levels."""

from __future__ import annotations

import os

import pytest

from qpformation._io import silenced


def test_silenced_drops_python_and_c_level_output(capfd: pytest.CaptureFixture[str]) -> None:
    print("before")
    with silenced():
        print("python-level chatter")
        os.write(1, b"c-level chatter\n")
        with silenced():                      # nested: free, and still silent
            print("nested")
    print("after")
    out = capfd.readouterr().out
    assert out == "before\nafter\n"


def test_silenced_capture_catches_the_c_level_streams(capfd: pytest.CaptureFixture[str]
                                                     ) -> None:
    with silenced(capture=True, stderr=True) as caught:
        os.write(1, b"one\n")
        os.write(2, b"two\n")
    assert caught.text == "one\ntwo\n"
    assert capfd.readouterr().out == ""
