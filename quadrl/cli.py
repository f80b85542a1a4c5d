"""The scripts' single error handler: an expected failure is one line on stderr and a
distinct exit status; a traceback only on request.

Exit codes (``docs/reliability.md``): 0 success, 1 unexpected error (a bug: traceback),
2 config, 3 run dir (held by another run, or holding one), 4 checkpoint, 5 I/O (``OSError``),
6 saved data, 7 training diverged. A sweep exits with the number of failed jobs (at most
125). ``HYDRA_FULL_ERROR=1`` or ``QUADRL_DEBUG=1`` re-raises with the full traceback.
"""

from __future__ import annotations

import os
import sys
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from typing import TypeVar

from quadrl.errors import IO_EXIT_CODE, QuadrlError

T = TypeVar("T")
MAX_EXIT = 125  # larger statuses mean "killed by a signal" to shells and schedulers


def debug_enabled() -> bool:
    """Whether tracebacks were asked for (``HYDRA_FULL_ERROR=1`` or ``QUADRL_DEBUG=1``)."""
    return any(os.environ.get(k, "") not in ("", "0") for k in ("HYDRA_FULL_ERROR", "QUADRL_DEBUG"))


def exit_code(err: BaseException) -> int | None:
    """The exit status of an expected failure, None for anything else (a bug)."""
    if isinstance(err, QuadrlError):
        return err.exit_code
    if isinstance(err, OSError):
        return IO_EXIT_CODE
    return None


def one_line(err: BaseException) -> str:
    """``err`` as a single line (library messages may wrap)."""
    text = " ".join(str(err).split())
    if isinstance(err, OSError) and not isinstance(err, QuadrlError):
        name = getattr(err, "filename", None)
        detail = err.strerror or text
        text = f"{detail}: {name}" if name else detail
    return text or type(err).__name__


def report(err: BaseException, prog: str) -> int:
    """Print ``err`` as ``prog: error: ...`` on stderr and return its exit status."""
    sys.stderr.write(f"{prog}: error: {one_line(err)}\n")
    return exit_code(err) or 1


@contextmanager
def handle_errors(prog: str) -> Iterator[None]:
    """Turn expected failures inside the block into one stderr line and ``sys.exit(code)``."""
    try:
        yield
    except Exception as err:
        code = exit_code(err)
        if code is None or debug_enabled():
            raise
        sys.exit(report(err, prog))


def call(fn: Callable[[], T], prog: str) -> T:
    """``fn()`` under :func:`handle_errors`."""
    with handle_errors(prog):
        return fn()
    raise AssertionError("unreachable")  # pragma: no cover
