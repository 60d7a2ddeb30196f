"""``ctcs sim`` argument handling (bad input → one-line error, exit status 2)."""

from __future__ import annotations

import pytest

from ctcs.cli.main import main


@pytest.mark.parametrize("argv,needle", [
    (["sim"], "exactly one of --task"),
    (["sim", "--preset", "paper/flying/5/20"], "preset"),
    (["sim", "--preset", "paper/sticking/5/20", "--video", "out.mp4"], ".gif"),
    (["sim", "--task", "/nonexistent/task.json"], "task"),
])
def test_bad_input_gives_one_line_error(argv, needle, capsys):
    assert main(argv) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and err.startswith("ctcs sim: error:")
    assert needle in err


def test_bad_duration_is_an_argparse_error(capsys):
    with pytest.raises(SystemExit) as e:
        main(["sim", "--preset", "paper/sticking/5/20", "--duration", "-1"])
    assert e.value.code == 2
