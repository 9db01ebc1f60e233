"""``auvhunt ARGS`` run in the test's own process (``cli.main``): its exit
code and what it printed, for the fast tier's command-line tests."""

from __future__ import annotations

import contextlib
import io
import warnings
from dataclasses import dataclass

import pytest

from auvhunt import cli


@dataclass
class Result:
    returncode: int
    stdout: str
    stderr: str


@pytest.fixture(autouse=True)
def _keep_warnings(monkeypatch: pytest.MonkeyPatch) -> None:
    """cli.main replaces warnings.showwarning; put it back after each test."""
    monkeypatch.setattr(warnings, "showwarning", warnings.showwarning)


def cli_run(*args: str) -> Result:
    """``auvhunt ARGS`` in this process: its exit code and what it printed."""
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        try:
            code = cli.main(list(args))
        except SystemExit as exc:  # argparse: --help, usage errors
            code = exc.code if isinstance(exc.code, int) else 1
    return Result(code, out.getvalue(), err.getvalue())
