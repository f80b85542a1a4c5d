"""What fails inside Hydra, before a script runs: one line naming the key, a distinct exit.

Composition errors (an unknown group option, a misspelt key, a wrong type) exit with the
config status 2, an output dir that cannot be created or written with the I/O status 5
(``quadrl/cli.py``, ``docs/reliability.md``). The subprocesses run in parallel; the
breadth of Hydra's failures is covered in process, through Hydra's compose API.
"""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest
from hydra import compose, initialize_config_dir

import quadrl.cli as cli
from quadrl.config import register_configs
from quadrl.errors import IO_EXIT_CODE, ConfigError
from quadrl.evaluation.config import register_eval_configs
from quadrl.rundir import RunDir
from quadrl.schema import did_you_mean

ROOT = Path(__file__).resolve().parents[2]
CONF = str(ROOT / "conf")
FAST = ["logger=none", "progress=false", "eval.enabled=false", "env.num_envs=64"]
FAST += ["collector.frames_per_batch=2048", "collector.total_frames=2048"]


def _env() -> dict[str, str]:
    env = {**os.environ, "WANDB_MODE": "disabled", "PYTHONPATH": str(ROOT), "OMP_NUM_THREADS": "1"}
    for key in ("HYDRA_FULL_ERROR", "QUADRL_DEBUG"):
        env.pop(key, None)
    return env


def test_scripts_report_hydra_failures_in_one_line_with_their_exit_code(tmp_path):
    train, evaluate = str(ROOT / "scripts/train.py"), str(ROOT / "scripts/eval.py")
    # composition errors: tests/training/test_config.py::test_bad_overrides_exit_nonzero_...
    # (train.py) and tests/evaluation/test_eval_script.py::test_bad_input_... (eval.py)
    cases = [  # (command, exit status, what the line must say)
        ([train, "hydra.run.dir=/proc/x/run", *FAST], IO_EXIT_CODE, "output dir: No such file"),
        ([evaluate, "hydra.run.dir=/proc", "controller=pd"], IO_EXIT_CODE, "/proc"),
        # Hydra composes every job of a sweep before it launches any: stop, leave no dir
        ([train, "-m", "algo=ppo,nope", "hydra.sweep.dir=made/sweep"], 2, "algo=nope is invalid"),
        # an empty output dir would be the cwd (an unset $OUT): refused before Hydra writes
        ([train, "hydra.run.dir=", *FAST], 2, "hydra.run.dir='' is invalid"),
        ([train, "-m", "seed=0,1", "hydra.sweep.dir=''", *FAST], 2, "hydra.sweep.dir='' is inv"),
        ([evaluate, "hydra.run.dir=''", "controller=pd"], 2, "hydra.run.dir='' is invalid"),
    ]
    procs = [
        subprocess.Popen(
            [sys.executable, *cmd],
            cwd=tmp_path,
            env=_env(),
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
        )
        for cmd, _, _ in cases
    ]
    for (cmd, code, says), proc in zip(cases, procs, strict=True):
        out, err = proc.communicate(timeout=300)
        lines = err.strip().splitlines()
        assert proc.returncode == code, (cmd, proc.returncode, err[-2000:])
        assert len(lines) == 1, (cmd, err[-2000:])  # no traceback, no Hydra notes
        prog = Path(cmd[0]).name
        assert lines[0].startswith(f"{prog}: error: ") and says in lines[0], (cmd, lines[0])
    assert not any(tmp_path.iterdir()), "a failed command left a dir behind"


def _hydra_error(config: str, *overrides: str) -> BaseException:
    register_configs()
    register_eval_configs()
    with initialize_config_dir(CONF, version_base="1.3"):
        try:
            compose(config, overrides=list(overrides))
        except Exception as err:
            return err
    raise AssertionError(f"{overrides} composed")


@pytest.mark.parametrize(
    ("config", "override", "message"),
    [
        ("config", "algo=nope", "algo=nope is invalid: algo has no config 'nope' (options: ppo,"),
        ("config", "env=nope", "env=nope is invalid: env has no config 'nope'"),
        ("config", "hydra/launcher=nope", "hydra/launcher=nope is invalid"),
        ("config", "optim.lrr=1", "optim.lrr is not a config key (did you mean optim.lr?)"),
        ("config", "nogroup=x", "nogroup is not a config key"),
        (  # an open mapping: a new entry needs Hydra's +
            "config",
            "env.distributions.train.arm_length=[0.1,0.2]",
            "env.distributions.train is not set: add a new entry with "
            "+env.distributions.train=VALUE",
        ),
        ("config", "collector.total_frames=abc", "collector.total_frames=abc is invalid: Value"),
        ("config", "model.hidden=1.5", "model.hidden=1.5 is invalid"),
        ("config", "optim=x", "optim=x is invalid"),
        ("config", "~nogroup", "'nogroup' does not exist"),
        ("config", "optim.lr=[1", "override 'optim.lr=[1' could not be parsed"),
        ("eval", "scenario=nope", "scenario=nope is invalid: scenario has no config 'nope'"),
        ("eval", "metrics.band_degg=1", "metrics.band_degg is not a config key (did you mean"),
        ("eval", "scenario.duration_s=abc", "scenario.duration_s=abc is invalid"),
        (  # arm lengths are swept one level up, not under params (was: "did you mean
            # scenario.params.total_lift?", the sibling spelt most alike)
            "eval",
            "scenario.params.arm_length=[0.3,0.6]",
            "scenario.params.arm_length is not a config key (did you mean scenario.arm_length?)",
        ),
        (  # a misspelt params field still gets its sibling
            "eval",
            "scenario.params.total_lif=1",
            "scenario.params.total_lif is not a config key (did you mean "
            "scenario.params.total_lift?)",
        ),
    ],
)
def test_hydra_composition_errors_become_one_config_line(monkeypatch, config, override, message):
    monkeypatch.setattr(sys, "argv", ["train.py", override])  # where the override is named
    failure = cli.hydra_failure(_hydra_error(config, override))
    assert isinstance(failure, ConfigError), failure
    assert message in str(failure) and "\n" not in str(failure), str(failure)


def test_did_you_mean_prefers_the_nearest_key_with_the_same_leaf():
    valid = ["env.params.arm_length", "scenario.arm_length", "scenario.params.total_lift"]
    hint = did_you_mean("scenario.params.arm_length", valid)  # was: the first, env.params.*
    assert hint == " (did you mean scenario.arm_length?)"
    assert did_you_mean("env.paramz.arm_length", valid) == " (did you mean env.params.arm_length?)"
    assert did_you_mean("scenario.params.total_lif", valid).endswith("params.total_lift?)")
    assert did_you_mean("optim.zzz", valid) == ""


def test_hydra_reporting_exits_with_the_code_or_hands_bugs_and_debug_back(monkeypatch, capsys):
    import hydra._internal.utils as hydra_utils

    for key in ("HYDRA_FULL_ERROR", "QUADRL_DEBUG"):
        monkeypatch.delenv(key, raising=False)
    monkeypatch.setattr(sys, "argv", ["x.py", "algo=nope"])
    composition = _hydra_error("config", "algo=nope")

    def fail(err):
        def f():
            raise err

        return f

    original = hydra_utils.run_and_report
    with cli._hydra_reporting("x.py"):
        with pytest.raises(SystemExit) as info:
            hydra_utils.run_and_report(fail(composition))
        assert info.value.code == 2
        with pytest.raises(SystemExit) as info:
            hydra_utils.run_and_report(fail(FileNotFoundError(2, "No such file", "/proc/x")))
        assert info.value.code == IO_EXIT_CODE
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 2 and err[0].startswith("x.py: error: algo=nope is invalid")
        assert "cannot create the output dir: No such file: /proc/x" in err[1]
        with pytest.raises(SystemExit) as info:  # a bug: Hydra's own report, status 1
            hydra_utils.run_and_report(fail(ZeroDivisionError("bug")))
        assert info.value.code == 1 and "ZeroDivisionError" in capsys.readouterr().err
        monkeypatch.setenv("HYDRA_FULL_ERROR", "1")  # asked for: the exception itself
        with pytest.raises(type(composition)):
            hydra_utils.run_and_report(fail(composition))
    assert hydra_utils.run_and_report is original


def test_a_run_dir_under_a_file_is_an_io_error_naming_the_dir(tmp_path):
    (tmp_path / "file").write_text("x")
    with pytest.raises(NotADirectoryError, match="cannot write the run dir") as info:
        RunDir(tmp_path / "file" / "run", ()).acquire()
    assert cli.exit_code(info.value) == IO_EXIT_CODE
    assert str(tmp_path / "file" / "run") in cli.one_line(info.value)


def test_plotting_refuses_an_unwritable_output_before_reading_anything(tmp_path, capsys):
    from quadrl.plotting.__main__ import main

    (tmp_path / "file").write_text("x")
    missing_input = str(tmp_path / "not_there")  # would be exit 2 if it were read first
    assert main(["mae", missing_input, "-o", "/proc/x/fig.png"]) == IO_EXIT_CODE
    assert main(["mae", missing_input, "-o", str(tmp_path / "file" / "fig.png")]) == IO_EXIT_CODE
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 2 and all(line.startswith("error: cannot write the figure") for line in err)
    assert main(["mae", missing_input, "-o", str(tmp_path / "new" / "fig.png")]) == 2
    assert not (tmp_path / "new").exists(), "the probe made the missing output dir"


@pytest.mark.parametrize(
    ("mode", "run", "sweep"), [("RUN", "", "s"), ("RUN", "  ", "s"), ("MULTIRUN", "r", "")]
)
def test_an_empty_output_dir_from_a_config_file_is_refused(mode, run, sweep):
    from types import SimpleNamespace

    from hydra.types import RunMode

    hc = SimpleNamespace(
        mode=RunMode[mode], run=SimpleNamespace(dir=run), sweep=SimpleNamespace(dir=sweep)
    )
    key = "hydra.sweep.dir" if mode == "MULTIRUN" else "hydra.run.dir"
    with pytest.raises(ConfigError, match=f"^{key}=.* is invalid: give the output dir"):
        cli.require_output_dir(hc)
    hc.run.dir = hc.sweep.dir = "."  # the current directory, on purpose
    cli.require_output_dir(hc)
