"""The scripts' single error handler: an expected failure is one line on stderr and a
distinct exit status; a traceback only on request.

Exit codes (``docs/reliability.md``): 0 success, 1 unexpected error (a bug: traceback),
2 config, 3 run dir (held by another run, or holding one), 4 checkpoint, 5 I/O (``OSError``),
6 saved data, 7 training diverged. A sweep exits with the number of failed jobs (at most
125). ``HYDRA_FULL_ERROR=1`` or ``QUADRL_DEBUG=1`` re-raises with the full traceback.

Two layers use it: :func:`handle_errors` around the work a script does, and
:func:`hydra_errors` around the ``@hydra.main`` entry point, for what fails inside Hydra
before the script runs (composing the config, creating the output dir).
"""

from __future__ import annotations

import dataclasses
import functools
import os
import sys
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from typing import Any, TypeVar

from hydra.types import RunMode

from quadrl.errors import IO_EXIT_CODE, ConfigError, QuadrlError
from quadrl.schema import did_you_mean

T = TypeVar("T")
MAX_EXIT = 125  # larger statuses mean "killed by a signal" to shells and schedulers
_CLEANUPS: list[Callable[[], None]] = []


def on_failure(cleanup: Callable[[], None]) -> None:
    """Run ``cleanup`` if Hydra fails with an expected failure (:func:`hydra_errors`), e.g.
    to remove a dir that Hydra made before the failure and nothing else wrote into."""
    _CLEANUPS.append(cleanup)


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


def require_output_dir(hydra_config: Any) -> None:
    """Refuse an empty ``hydra.run.dir`` (``hydra.sweep.dir`` with ``-m``): Hydra takes it
    as the current directory, so ``hydra.run.dir=$OUT`` with ``OUT`` unset would write the
    run's files among whatever is there. ``hydra.run.dir=.`` says so on purpose. An empty
    dir on the command line is refused before Hydra creates anything (:func:`hydra_errors`);
    this is for one set in a config file.

    Raises:
        ConfigError: the dir is empty or blank.
    """
    multirun = hydra_config.mode == RunMode.MULTIRUN
    key = "hydra.sweep.dir" if multirun else "hydra.run.dir"
    given = hydra_config.sweep.dir if multirun else hydra_config.run.dir
    if given is None or not str(given).strip():
        raise _empty_output_dir(key, given)


def _empty_output_dir(key: str, given: Any) -> ConfigError:
    return ConfigError(
        f"{key}={given!r} is invalid: give the output dir (. for the current directory)"
    )


def _empty_output_dir_override() -> ConfigError | None:
    """The refusal of an empty output dir given on the command line, or None."""
    multirun = any(a in ("-m", "--multirun") for a in sys.argv[1:])
    arg = _override_for("hydra.sweep.dir" if multirun else "hydra.run.dir")
    if arg is None:
        return None
    from hydra.core.override_parser.overrides_parser import OverridesParser

    try:
        override = OverridesParser.create().parse_override(arg)
    except Exception:  # Hydra reports an override it cannot parse
        return None
    value = override.value()
    if isinstance(value, str) and not value.strip():
        return _empty_output_dir(override.key_or_group, value)
    return None


def call(fn: Callable[[], T], prog: str) -> T:
    """``fn()`` under :func:`handle_errors`."""
    with handle_errors(prog):
        return fn()
    raise AssertionError("unreachable")  # pragma: no cover


def _first_line(text: str) -> str:
    lines = [line.strip() for line in str(text).splitlines() if line.strip()]
    return lines[0] if lines else ""


def _cli_overrides() -> list[str]:
    return [a for a in sys.argv[1:] if not a.startswith("-")]


def _override_for(key: str) -> str | None:
    """The command-line override that sets ``key`` (``key=value``, ``+key=...``)."""
    for arg in _cli_overrides():
        if arg.lstrip("+~").split("=", 1)[0] == key:
            return arg.lstrip("+~")
    return None


def _unparsable_override() -> str | None:
    from hydra.core.override_parser.overrides_parser import OverridesParser

    parser = OverridesParser.create()
    for arg in _cli_overrides():
        try:
            parser.parse_overrides([arg])
        except Exception:
            return arg
    return None


def _unknown_key(cause: Any) -> str:
    """``KEY is not a config key (did you mean ...?)`` from an OmegaConf key error."""
    key = str(cause.full_key or cause.key)
    obj = cause.object_type
    valid: list[str] = []
    if obj is not None and dataclasses.is_dataclass(obj):
        prefix = key.rsplit(".", 1)[0] + "." if "." in key else ""
        valid = [prefix + f.name for f in dataclasses.fields(obj)]
        # a key set one level up (scenario.params.arm_length: arm lengths are swept with
        # scenario.arm_length) beats a sibling that is merely spelt alike (total_lift)
        leaf = key.rsplit(".", 1)[-1]
        if not any(v.rsplit(".", 1)[-1] == leaf for v in valid):
            valid = [k for k in [_ancestor_key(cause, leaf)] if k] or valid
    elif "." in key:  # an open mapping (env.distributions.NAME): new entries take a +
        parent = getattr(cause, "parent_node", None)
        entries = f" (set: {', '.join(map(str, parent.keys()))})" if parent else ""
        return f"{key} is not set{entries}: add a new entry with +{key}=VALUE"
    return f"{key} is not a config key{did_you_mean(key, valid)}"


def _ancestor_key(cause: Any, leaf: str) -> str | None:
    """The full key of ``leaf`` in the nearest config node above the unknown key's parent
    that has it, or None."""
    node = getattr(cause, "parent_node", None)
    node = node._get_parent() if node is not None else None
    while node is not None:
        if hasattr(node, "keys") and leaf in map(str, node.keys()):
            path = node._get_full_key(None)
            return f"{path}.{leaf}" if path else leaf
        node = node._get_parent()
    return None


def hydra_failure(err: BaseException) -> ConfigError | OSError | QuadrlError | None:
    """What went wrong inside Hydra, as one of our expected failures (None: a bug).

    Hydra reports its own errors (``hydra._internal.utils.run_and_report``) with several
    lines and exit status 1; this maps them to one line naming the key:

    - an unknown group option (``algo=nope``, ``MissingConfigException``): the options;
    - a misspelt plain key (``optim.lrr=1``): the nearest valid key;
    - a wrong type (``collector.total_frames=abc``): the override and what was expected;
    - an override the grammar rejects, an interpolation that cannot be resolved;
    - an ``OSError`` (the output dir cannot be created or written): exit status 5;
    - one of ours raised inside Hydra (a resolver, a callback): as it is.
    """
    from hydra.errors import (
        ConfigCompositionException,
        MissingConfigException,
        OverrideParseException,
    )
    from omegaconf.errors import (
        ConfigAttributeError,
        ConfigKeyError,
        OmegaConfBaseException,
        ValidationError,
    )

    chain: list[BaseException] = []
    e: BaseException | None = err
    while e is not None and e not in chain:
        chain.append(e)
        e = e.__cause__ or e.__context__
    ours = next((c for c in chain if isinstance(c, QuadrlError)), None)
    if ours is not None:
        return ours
    if isinstance(err, MissingConfigException):
        missing = str(err.missing_cfg_file or "")
        if "/" in missing and err.options is not None:
            group, name = missing.rsplit("/", 1)
            options = ", ".join(err.options) or "none"
            return ConfigError(
                f"{group}={name} is invalid: {group} has no config {name!r} (options: {options})"
            )
        return ConfigError(_first_line(str(err)))
    if isinstance(err, OverrideParseException):
        arg = _unparsable_override()
        where = f"override {arg!r}" if arg else "an override"
        return ConfigError(f"{where} could not be parsed: {_first_line(str(err))}")
    cause = err.__cause__ if isinstance(err, ConfigCompositionException) else err
    if isinstance(cause, ConfigAttributeError | ConfigKeyError) and cause.full_key:
        return ConfigError(_unknown_key(cause))
    if isinstance(cause, ValidationError) and cause.full_key:
        given = _override_for(str(cause.full_key)) or str(cause.full_key)
        return ConfigError(f"{given} is invalid: {_first_line(cause.msg or str(cause))}")
    if isinstance(cause, OmegaConfBaseException):
        where = f"{cause.full_key}: " if cause.full_key else ""
        return ConfigError(where + _first_line(cause.msg or str(cause)))
    if isinstance(err, ConfigCompositionException):
        return ConfigError(_first_line(str(err)))
    if isinstance(err, OSError):
        return err
    return None


def _report_hydra_failure(err: OSError | QuadrlError, prog: str) -> int:
    if isinstance(err, OSError) and not isinstance(err, QuadrlError):
        sys.stderr.write(
            f"{prog}: error: cannot create the output dir: {one_line(err)} (give a writable "
            "hydra.run.dir, or hydra.sweep.dir with -m)\n"
        )
        return IO_EXIT_CODE
    return report(err, prog)


@contextmanager
def _hydra_reporting(prog: str) -> Iterator[None]:
    import hydra._internal.utils as hydra_utils

    hydra_report = hydra_utils.run_and_report

    def run_and_report(func: Callable[[], Any]) -> Any:
        try:
            return func()
        except Exception as err:
            failure = None if debug_enabled() else hydra_failure(err)
            if failure is None:  # a bug, or tracebacks asked for: Hydra's own report
                caught = err

                def again() -> Any:
                    raise caught

                return hydra_report(again)
            for cleanup in _CLEANUPS:
                cleanup()
            sys.exit(_report_hydra_failure(failure, prog))

    hydra_utils.run_and_report = run_and_report  # what hydra.main calls (Hydra 1.3)
    try:
        yield
    finally:
        hydra_utils.run_and_report = hydra_report
        _CLEANUPS.clear()


def hydra_errors(prog: str) -> Callable[[Callable[[], None]], Callable[[], None]]:
    """Decorate a ``@hydra.main`` entry point so that Hydra's own failures (composition,
    output dir) are one line on stderr and a distinct exit status (:func:`hydra_failure`).

    Hydra 1.3 routes every failure of composing the config and creating the output dir
    through ``hydra._internal.utils.run_and_report``, which prints several lines and exits
    1; while the entry point runs, that function is replaced by one that maps expected
    failures to our exit codes and hands anything else (a bug) back to Hydra's report.

    Example::

        @hydra_errors("train.py")
        @hydra.main(version_base="1.3", config_path="../conf", config_name="config")
        def main(cfg: DictConfig) -> None: ...
    """

    def wrap(entry: Callable[[], None]) -> Callable[[], None]:
        @functools.wraps(entry)
        def wrapped() -> None:
            refusal = _empty_output_dir_override()  # before Hydra writes into the cwd
            if refusal is not None:
                sys.exit(report(refusal, prog))
            with _hydra_reporting(prog):
                entry()

        return wrapped

    return wrap
