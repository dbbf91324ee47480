"""Running the command line in-process from tests: ``run_cli`` and the one-line error contract."""

from __future__ import annotations

import contextlib
import io

from daejnea.cli import main


def run_cli(argv) -> tuple[int, str, str]:
    """``main(argv)`` with stdout and stderr captured (usable from module-scoped fixtures)."""
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        rc = main([str(a) for a in argv])
    return rc, out.getvalue(), err.getvalue()


def one_error_line(err: str) -> str:
    """The single ``daejnea: error: ...`` line of ``err`` (no traceback)."""
    lines = err.splitlines()
    assert len(lines) == 1, err
    assert lines[0].startswith("daejnea: error: "), err
    assert "Traceback" not in err
    return lines[0]
