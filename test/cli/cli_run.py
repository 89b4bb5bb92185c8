"""``servo-backlash ARGV`` run in the test's own process, as the tests of test/cli run it."""

from __future__ import annotations

from collections.abc import Sequence

import pytest

from servo_backlash.cli.main import main


def run_cli(capsys: pytest.CaptureFixture[str], argv: Sequence[object]) -> tuple[int, str, str]:
    """(exit status, stdout, stderr) of ``main(argv)`` (each item as str), argparse's exits
    included; what was captured before is dropped, and a traceback on stderr fails the test."""
    capsys.readouterr()
    try:
        code = main([str(item) for item in argv])
    except SystemExit as error:  # argparse's errors
        assert isinstance(error.code, int)
        code = error.code
    out, err = capsys.readouterr()
    assert 'Traceback' not in err
    return code, out, err
