"""The command line called in-process by the tests: its exit code, stdout and stderr."""
from __future__ import annotations

from cosim.cli.main import main


def cli(capsys, *args) -> tuple[int, str, str]:
    """``vessel-cosim ARGS`` in this process: (exit code, stdout, stderr)."""
    code = main([str(a) for a in args])
    out, err = capsys.readouterr()
    return code, out, err


def one_error(capsys, *args) -> str:
    """The one line a user mistake gives: exit code 2, one ``vessel-cosim: error:`` line, no traceback."""
    code, out, err = cli(capsys, *args)
    assert code == 2, (code, out, err)
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    assert lines[0].startswith("vessel-cosim: error: "), err
    assert "Traceback" not in err
    return lines[0]
