"""One training job from a composed Hydra config: validate, own the run dir, train, evaluate.

Order of work (``docs/reliability.md``): every check that needs no run dir (:func:`plan`),
then the run dir's lock (:class:`~quadrl.rundir.RunDir`), then the checks that need the
dir's content, and only then the first write. A command that fails before the lock leaves
nothing behind; one that fails after it leaves ``FAILED`` and ``status.json`` saying why.
"""

from __future__ import annotations

import dataclasses
import logging
import math
import os
import shutil
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from omegaconf import DictConfig, OmegaConf

from quadrl.checkpoint import load_checkpoint, resolve_checkpoint
from quadrl.config import (
    TrainConfig,
    check_keys,
    check_override_types,
    flat_value,
    over_schema,
    parse_overrides,
    to_train_config,
)
from quadrl.errors import ConfigError, RunDirError
from quadrl.policies import load_policy
from quadrl.rundir import (
    RunDir,
    record_failure,
    remove_if_empty,
    write_status,
)
from quadrl.training.loop import TrainResult, resolve_device, train
from quadrl.training.schedule import LinearDecay

log = logging.getLogger(__name__)

# Keys a resumed run may change; any other override must equal the run's stored value.
RESUME_OVERRIDABLE = (
    "resume",
    "progress",
    "device",
    "torch_threads",
    "compile",
    "collector.total_frames",
    "eval.enabled",
    "eval.plot",
    "checkpoint.every_iters",
)


@dataclass
class Plan:
    """What a training command will do, decided before anything is written.

    Attributes:
        typed: the validated config of the run.
        container: the same as plain containers (saved as ``config.yaml``).
        run_dir: the dir written (the checkpoint's dir when resuming).
        mode: ``fresh``, ``resume`` or ``skip`` (``resume=auto`` of a finished run).
        checkpoint: the checkpoint continued, if any.
        iteration: the checkpoint's iteration (0 for a fresh run).
        finished: the continued run had finished its budget (its outputs are versioned).
        auto: ``resume=auto`` asked for it.
    """

    typed: TrainConfig
    container: dict[str, Any]
    run_dir: Path
    mode: str
    checkpoint: Path | None = None
    iteration: int = 0
    finished: bool = False
    auto: bool = False


def override_keys(overrides: list[str] | None) -> list[str]:
    """The config keys (or group names) a list of Hydra overrides sets, ``hydra.*`` left out."""
    if not overrides:
        return []
    keys = [o.key_or_group for o in parse_overrides(overrides)]
    return [k for k in keys if k != "hydra" and not k.startswith(("hydra.", "hydra/"))]


def _container(cfg: DictConfig) -> dict[str, Any]:
    container = OmegaConf.to_container(cfg, resolve=True)
    assert isinstance(container, dict)
    return {str(k): v for k, v in container.items()}


def _differing(cfg: DictConfig, saved: DictConfig, keys: list[str]) -> list[str]:
    out = []
    for key in keys:
        if key in RESUME_OVERRIDABLE:
            continue
        given, stored = flat_value(OmegaConf.select(cfg, key)), flat_value(saved_select(saved, key))
        if given != stored:
            out.append(f"{key}={given!r} (the run has {stored!r})")
    return out


def saved_select(saved: DictConfig, key: str) -> Any:
    return OmegaConf.select(saved, key, throw_on_missing=False)


def _iterations(container: dict[str, Any]) -> int:
    c = container["collector"]
    return math.ceil(int(c["total_frames"]) / int(c["frames_per_batch"]))


def plan(cfg: DictConfig, run_dir: str | Path, overrides: list[str] | None = None) -> Plan:
    """Validate everything that can be checked without writing, and decide what to do.

    ``resume=PATH`` continues the checkpoint at PATH in its own run dir; ``resume=auto``
    continues ``run_dir``'s checkpoint if there is one and starts fresh otherwise. Either way
    the given overrides must equal the run's stored values, except the
    :data:`RESUME_OVERRIDABLE` keys, so that a requeued job can repeat its original command.

    Raises:
        ConfigError: a bad value, a differing override, or a budget that cannot be resumed.
        CheckpointError: the checkpoint is missing or unreadable.
    """
    check_keys(cfg, TrainConfig)
    check_override_types(overrides, TrainConfig)
    resume = cfg.get("resume")
    auto = resume == "auto"
    keys = override_keys(overrides)
    run_dir = Path(run_dir)
    if resume is None or (auto and not RunDir(run_dir).checkpoint.is_file()):
        typed = to_train_config(cfg)
        resolve_device(typed.device)
        if auto:
            fresh = dataclasses.replace(typed, resume=None)  # nothing to load yet
            return Plan(fresh, _container(cfg), run_dir, "fresh", auto=True)
        return Plan(typed, _container(cfg), run_dir, "fresh")
    # a resumed run is the stored config plus the RESUME_OVERRIDABLE overrides: that is what
    # is validated, not this command's defaults (a budget that fits the run's batch, not the
    # default one; a device stored in the run that this machine lacks)
    ckpt = RunDir(run_dir).checkpoint if auto else resolve_checkpoint(resume)
    payload = load_checkpoint(ckpt)
    saved = OmegaConf.create(payload["config"])
    differing = _differing(cfg, saved, keys)
    if differing:
        raise ConfigError(
            f"resume={resume} continues {ckpt.parent} with its stored config, but "
            f"these overrides differ from it: {'; '.join(differing)}. Only "
            f"{', '.join(RESUME_OVERRIDABLE)} may change on resume"
        )
    for key in keys:
        if key in RESUME_OVERRIDABLE:
            OmegaConf.update(saved, key, flat_value(OmegaConf.select(cfg, key)), force_add=True)
    OmegaConf.update(saved, "resume", str(ckpt))
    merged = over_schema(saved)
    typed = to_train_config(merged)
    container = _container(merged)
    iteration = int(payload["iteration"])
    n_old, n_new = _iterations(payload["config"]), _iterations(container)
    total = container["collector"]["total_frames"]
    if iteration >= n_new:
        if auto and iteration == n_new:
            return Plan(typed, container, ckpt.parent, "skip", ckpt, iteration, True)
        raise ConfigError(
            f"resume={cfg.resume} is invalid: that run already trained {iteration} iterations "
            f"and collector.total_frames={total} asks for {n_new}; give a larger "
            "collector.total_frames to train it further"
        )
    resolve_device(typed.device)  # the run's own device, unless device= was given
    finished = iteration >= n_old
    schedule = LinearDecay.from_checkpoint(payload, typed.optim.lr, n_old)
    if finished and typed.optim.anneal_lr and schedule.lr(iteration) <= 0.0:
        raise ConfigError(
            f"resume={cfg.resume} with collector.total_frames={total} is refused: that run "
            f"finished its {n_old} iterations with optim.anneal_lr=true, so its learning rate "
            "has decayed to 0 and more frames would not change the policy; start a new run "
            "with the larger budget instead (docs/reliability.md, resume)"
        )
    return Plan(typed, container, ckpt.parent, "resume", ckpt, iteration, finished)


def prepare(
    cfg: DictConfig, overrides: list[str] | None = None, run_dir: str | Path | None = None
) -> tuple[TrainConfig, dict[str, Any], Path | None]:
    """:func:`plan` for callers that run :func:`~quadrl.training.loop.train` themselves.

    Returns:
        The typed config, the same as plain containers, and the run dir to resume in (or None).
    """
    if run_dir is None and cfg.get("resume") == "auto":
        raise ConfigError("resume=auto needs the run dir it continues")
    p = plan(cfg, run_dir or Path.cwd(), overrides)
    return p.typed, p.container, (p.run_dir if p.mode != "fresh" else None)


def _archive_finished(run_dir: Path, iteration: int) -> Path:
    """Move a finished run's final outputs to ``versions/iter<N>/`` (with a copy of its
    checkpoint) before an extension of its budget replaces them."""
    layout = RunDir(run_dir)
    dest = layout.version(iteration)
    if dest.exists():
        raise RunDirError(f"{dest} exists already: the finished outputs were versioned before")
    dest.mkdir(parents=True)
    for name in RunDir.FINISHED_OUTPUTS:
        if (run_dir / name).exists():
            os.replace(run_dir / name, dest / name)
    shutil.copy2(layout.checkpoint, RunDir(dest).checkpoint)
    return dest


def _start_fresh_in_partial(rd: RunDir, container: dict[str, Any]) -> None:
    """``resume=auto`` with no checkpoint in a dir that holds a run killed before its first
    checkpoint: restart it from scratch if it is the same run, refuse otherwise."""
    stored_path = rd.config
    existing = rd.existing()
    same = False
    if stored_path.is_file():
        stored = OmegaConf.to_container(OmegaConf.load(stored_path), resolve=True)
        assert isinstance(stored, dict)
        drop = {k for k in RESUME_OVERRIDABLE if "." not in k}
        strip = {k: v for k, v in stored.items() if k not in drop}
        mine = {k: v for k, v in container.items() if k not in drop}
        for d in (strip, mine):
            for key in RESUME_OVERRIDABLE:
                if "." in key:
                    head, leaf = key.split(".", 1)
                    if isinstance(d.get(head), dict):
                        d[head] = {k: v for k, v in d[head].items() if k != leaf}
        same = strip == mine
    if not same or rd.train_summary.exists():
        raise RunDirError(
            f"run dir {rd.path} holds a different run ({', '.join(existing)}) and no checkpoint: "
            "resume=auto will not overwrite it; choose another hydra.run.dir"
        )
    log.info("resume=auto: %s has no checkpoint yet, starting the run again", rd.path)
    for name in (RunDir.LOGS, RunDir.WANDB):
        shutil.rmtree(rd.path / name, ignore_errors=True)
    for path in (rd.failed, rd.status, rd.config):
        path.unlink(missing_ok=True)


EndOfTraining = Callable[..., str]
"""``evaluate(policy, run_dir, plot=bool) -> report``: the evaluation a run ends with when
``eval.enabled`` (the application passes :func:`quadrl.evaluation.end_of_training`;
training itself does not import the evaluation layer above it)."""


def run(
    cfg: DictConfig,
    run_dir: str | Path,
    overrides: list[str] | None = None,
    evaluate: EndOfTraining | None = None,
) -> dict[str, Any]:
    """Train ``cfg`` into ``run_dir`` (or continue a run) and, if enabled, evaluate it.

    Args:
        cfg: the composed config.
        run_dir: Hydra's run dir; a ``resume=PATH`` run writes into PATH's dir instead, and
            ``run_dir`` is removed if it is empty.
        overrides: the command-line overrides, compared with a resumed run's config.
        evaluate: the end-of-training evaluation, required when ``eval.enabled``
            (``scripts/train.py`` passes :func:`quadrl.evaluation.end_of_training`).

    Returns:
        A summary (``status``: ``finished`` or ``skipped``, frames, timings, final return).

    Raises:
        ConfigError, CheckpointError: before anything is written.
        RunDirError: the dir is held by another process or holds another run (nothing written).
        DivergenceError: training diverged (``FAILED``; the last good checkpoint is kept).
    """
    run_dir = Path(run_dir)
    p = plan(cfg, run_dir, overrides)
    if p.typed.eval.enabled and evaluate is None:
        raise TypeError(
            "run() with eval.enabled=true needs evaluate= (e.g. "
            "quadrl.evaluation.end_of_training), or set eval.enabled=false"
        )
    if p.run_dir.resolve() != run_dir.resolve():
        remove_if_empty(run_dir)  # Hydra made it; this command writes into the resumed run
    if p.mode == "skip":
        log.info("resume=auto: %s already finished its budget; nothing to do", p.run_dir)
        return {"status": "skipped", "variant": p.typed.variant, "run_dir": str(p.run_dir)}
    with RunDir(p.run_dir, RunDir.TRAIN_ARTEFACTS) as rd:
        existing = rd.existing()
        if p.mode == "fresh" and existing:
            if p.auto:
                _start_fresh_in_partial(rd, p.container)
            else:
                raise RunDirError(
                    f"run dir {rd.path} already holds a run ({', '.join(existing)}): continue it "
                    f"with resume={rd.path} (or resume=auto), or choose another hydra.run.dir"
                )
        if p.mode == "resume":
            # decided before the lock: make sure no other run moved the checkpoint since
            p = plan(cfg, run_dir, overrides)
            if p.mode == "skip":
                return {"status": "skipped", "variant": p.typed.variant, "run_dir": str(rd.path)}
        return _train_in(rd, p, overrides, evaluate)


def _train_in(
    rd: RunDir, p: Plan, overrides: list[str] | None, evaluate: EndOfTraining | None
) -> dict[str, Any]:
    typed, run_dir = p.typed, rd.path
    rd.attach_log(RunDir.TRAIN_LOG)
    fields = {"variant": typed.variant, "seed": typed.seed, "overrides": list(overrides or [])}
    try:
        if p.finished:
            dest = _archive_finished(run_dir, p.iteration)
            log.info("the finished run's outputs were moved to %s", dest)
        rd.failed.unlink(missing_ok=True)
        tmp = rd.config.with_name(rd.CONFIG + ".tmp")
        tmp.write_text(OmegaConf.to_yaml(OmegaConf.create(p.container)))
        os.replace(tmp, rd.config)
        if p.mode == "fresh":
            rd.overrides.write_text(OmegaConf.to_yaml(list(overrides or [])))
        write_status(rd, "running", **fields)
        log.info("training %s (seed %d) into %s", typed.variant, typed.seed, run_dir)
        result: TrainResult = train(typed, run_dir, p.container)
        summary: dict[str, Any] = {
            "status": "finished",
            "variant": typed.variant,
            "seed": typed.seed,
            "frames": result.frames,
            "iterations": result.iterations,
            "wall_time_s": result.wall_time_s,
            "fps": result.history[-1]["fps"] if result.history else None,
            "final_return_mean": _last(result.history, "return_mean"),
            "final_crash_fraction": _last(result.history, "crash_fraction"),
            "checkpoint": str(result.checkpoint),
        }
        if typed.eval.enabled:
            assert evaluate is not None  # checked before any work
            summary["evaluation"] = evaluate(
                load_policy(result.checkpoint), run_dir, plot=typed.eval.plot
            )
        rd.write_json(RunDir.TRAIN_SUMMARY, summary)
        final = {k: v for k, v in summary.items() if k not in ("evaluation", "status")}
        write_status(rd, "finished", **{**fields, **final})
        return summary
    except BaseException as err:
        record_failure(rd, err, overrides, variant=typed.variant, seed=typed.seed)
        raise


def _last(history: list[dict[str, float]], key: str) -> float | None:
    for row in reversed(history):
        if key in row:
            return row[key]
    return None
