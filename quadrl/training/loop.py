"""The training loop: TorchRL Collector -> GAE -> ReplayBuffer minibatches -> PPO/DWC update.

A thin wiring of TorchRL pieces that reads top to bottom (CleanRL style) rather than
TorchRL's ``Trainer``: the loop needs a once-per-iteration ``alpha_IS`` update, exact resume
(:class:`~quadrl.training.state.TrainState`) and atomic checkpoints, which the Trainer's
hooks and its own checkpointing would only wrap.
"""

from __future__ import annotations

import logging
import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import torch
from omegaconf import OmegaConf
from tensordict import TensorDictBase
from tensordict.nn import TensorDictModule
from torch import Tensor
from torchrl.collectors import Collector
from torchrl.data import LazyTensorStorage, ReplayBuffer, SamplerWithoutReplacement
from torchrl.modules import ProbabilisticActor
from tqdm.auto import tqdm

from quadrl import keys
from quadrl.config import AlgoConfig, ConfigError, TrainConfig, check_device_available
from quadrl.envs.factory import collection_env
from quadrl.errors import CheckpointError
from quadrl.models import collection_policy
from quadrl.objectives import LOSS_KEYS, BatchReuseBuffer, ReuseSampler
from quadrl.objectives.loss import IS_TRACE
from quadrl.objectives.values import gae_in_one_pass
from quadrl.rundir import RunDir
from quadrl.training.convergence import ConvergenceEvaluator
from quadrl.training.episodes import EpisodeWindow
from quadrl.training.factory import Learner, build_learner, make_reuse_buffer
from quadrl.training.guard import check_finite
from quadrl.training.logger import RunLogger, route_torchrl_logging, truncate_csv
from quadrl.training.packed import PackedLayout
from quadrl.training.schedule import LinearDecay
from quadrl.training.state import TrainState
from quadrl.training.threads import AUTO, apply_threads
from quadrl.transforms.normalization import observation_norm_state

__all__ = [
    "TrainResult",
    "collector_options",
    "compute_advantages",
    "loss_keys",
    "minibatches",
    "ppo_epochs",
    "resolve_device",
    "train",
]

log = logging.getLogger(__name__)


@dataclass
class TrainResult:
    run_dir: Path
    checkpoint: Path
    frames: int
    iterations: int
    wall_time_s: float
    history: list[dict[str, float]] = field(default_factory=list)


def resolve_device(name: str) -> torch.device:
    """``name`` as a device of this machine; an unavailable one raises :class:`ConfigError`."""
    check_device_available(name)
    return torch.device(name)


def train(
    cfg: TrainConfig,
    run_dir: str | Path,
    config_container: dict[str, Any] | None = None,
    max_iterations: int | None = None,
    callback: Callable[[dict[str, float], Any], bool] | None = None,
) -> TrainResult:
    """Train ``cfg.variant`` and write logs and checkpoints under ``run_dir``.

    Args:
        cfg: validated config.
        run_dir: output folder (the Hydra run dir).
        config_container: the resolved config as plain containers, stored in checkpoints and
            logged to wandb.
        max_iterations: stop after this many iterations of this call (tests), checkpointing
            as at the end.
        callback: called after every iteration with that iteration's stats and the actor;
            returning True stops training (checkpointing as at the end). Benchmarks use it
            to stop at a performance threshold.
    """
    run_dir = Path(run_dir)
    device = resolve_device(cfg.device)
    route_torchrl_logging()
    apply_threads(cfg.torch_threads)
    torch.manual_seed(cfg.seed)
    config = config_container if config_container is not None else _asdict(cfg)

    saved = TrainState.load(cfg.resume, map_location=device) if cfg.resume else None
    learner = build_learner(cfg, device)
    env, actor, loss_module, optim = learner.env, learner.actor, learner.loss, learner.optim

    fpb = cfg.collector.frames_per_batch
    n_iters = max(1, math.ceil(cfg.collector.total_frames / fpb))
    iteration, frames = (saved.iteration, saved.frames) if saved is not None else (0, 0)
    if iteration >= n_iters:
        raise ConfigError(
            f"resume={cfg.resume!r} is invalid: that run already finished its {n_iters} iterations"
        )
    schedule = LinearDecay(0, cfg.optim.lr, n_iters)
    if saved is not None:
        n_old = math.ceil(int(saved.config["collector"]["total_frames"]) / fpb)
        schedule = saved.schedule(cfg.optim.lr, n_old).extended(iteration, n_iters)

    # compile: the loss (AOTAutograd compiles its backward with it) and, through the
    # Collector's own option, the policy; measured slower on CPU (docs/benchmarks.md)
    loss_fn = torch.compile(loss_module) if cfg.compile else loss_module
    collector = Collector(
        collection_env(env),  # the bare env when every transform is fused into its step
        training_policy(actor, cfg.algo),
        compile_policy=True if cfg.compile else None,
        frames_per_batch=fpb,
        total_frames=(n_iters - iteration) * fpb,
        split_trajs=False,
        device=device,
        auto_register_policy_transforms=False,
        **collector_options(),
    )
    replay = ReplayBuffer(
        storage=LazyTensorStorage(fpb, device=device),
        sampler=SamplerWithoutReplacement(),
        batch_size=fpb // cfg.algo.num_minibatches,
    )
    reuse = make_reuse_buffer(cfg.algo)
    evaluator = None
    if cfg.eval.convergence_every > 0:
        evaluator = ConvergenceEvaluator(
            cfg.env, cfg.sas, cfg.eval.convergence_starts, cfg.eval.convergence_seed, device
        )
    episodes = EpisodeWindow(cfg.env.num_envs)
    saved_iteration: int | None = None  # the last checkpoint on disk (divergence keeps it)
    if saved is not None:  # last before the first batch: nothing may draw after the RNGs
        try:
            saved.restore(learner=learner, collector=collector, episodes=episodes, reuse=reuse)
        except (KeyError, RuntimeError, ValueError, TypeError) as err:
            collector.shutdown()
            msg = " ".join(str(err).split())[:300]
            raise CheckpointError(
                f"checkpoint {cfg.resume} does not match its config: {msg}"
            ) from None
        saved_iteration = iteration
        truncate_csv(run_dir, frames)  # rows a killed run logged after its checkpoint
    logger = RunLogger(
        cfg.logger,
        run_dir,
        run_dir.name,
        {**config, "variant": cfg.variant},
        saved.wandb_id if saved is not None else None,
    )
    ckpt_path = RunDir(run_dir).checkpoint
    history: list[dict[str, float]] = []
    start_time, start_frames = time.perf_counter(), frames
    bar = tqdm(
        total=n_iters * fpb,
        initial=frames,
        unit="frames",
        disable=not cfg.progress,
        dynamic_ncols=True,
    )
    try:
        for batch in collector:
            t_update = time.perf_counter()
            if cfg.torch_threads == AUTO:  # others may have started (or stopped) meanwhile
                apply_threads(AUTO)
            env.base_env.check_actions()  # on CUDA the per-step check is deferred to here
            if cfg.optim.anneal_lr:
                for group in optim.param_groups:  # the floor: DISC l. 397
                    group["lr"] = max(cfg.optim.lr_min, schedule.lr(iteration))
            data, stats = compute_advantages(batch, learner, reuse)
            sample, minibatch_size = minibatches(cfg.algo, data, batch.numel(), replay, reuse)
            stats = ppo_epochs(cfg, sample, learner, loss_fn) | stats
            stats["minibatch_size"] = float(minibatch_size)
            # Eq. 12, once per iteration from the mean J_IS (a NaN is the guard's to stop)
            if cfg.algo.loss == "dwc" and math.isfinite(stats.get("J_IS", math.nan)):
                stats["alpha_is"] = float(loss_module.update_alpha_is(stats["J_IS"]))  # Eq. 12
            # before anything is logged or saved: a NaN must not replace the last good state
            check_finite(stats, loss_module, iteration + 1, ckpt_path, saved_iteration)
            iteration += 1
            frames += batch.numel()
            stats["episodes"] = float(episodes.add(batch))
            stats.update(episodes.stats())
            elapsed = time.perf_counter() - start_time
            stats.update(
                iteration=iteration,
                frames=frames,
                fps=(frames - start_frames) / max(elapsed, 1e-9),
                update_time_s=time.perf_counter() - t_update,
                lr=optim.param_groups[0]["lr"],
                torch_threads=float(torch.get_num_threads()),  # auto's pick, for the reader
            )
            if evaluator is not None and (
                iteration % cfg.eval.convergence_every == 0 or iteration == n_iters
            ):
                stats.update(evaluator(actor, observation_norm_state(env.transform)))
            history.append(stats)
            if iteration % cfg.logger.log_every == 0 or iteration == n_iters:
                logger.log(stats, step=frames)
            bar.update(batch.numel())
            bar.set_postfix(
                fps=f"{stats['fps']:.0f}", ret=f"{stats.get('return_mean', float('nan')):.1f}"
            )
            stop = max_iterations is not None and len(history) >= max_iterations
            if callback is not None and callback(stats, actor):
                stop = True
            if iteration % cfg.checkpoint.every_iters == 0 or iteration == n_iters or stop:
                TrainState.capture(
                    config=config,
                    variant=cfg.variant,
                    iteration=iteration,
                    frames=frames,
                    learner=learner,
                    collector=collector,
                    schedule=schedule,
                    episodes=episodes,
                    reuse=reuse,
                    wandb_id=logger.wandb_id,
                ).save(ckpt_path)
                saved_iteration = iteration
            if stop:
                break
    finally:
        bar.close()
        collector.shutdown()
        logger.close()
    return TrainResult(
        run_dir, ckpt_path, frames, iteration, time.perf_counter() - start_time, history
    )


def compute_advantages(
    batch: TensorDictBase, learner: Learner, reuse: BatchReuseBuffer | None = None
) -> tuple[TensorDictBase, dict[str, float]]:
    """Advantages and value targets of one collected ``(N, T)`` batch, before the epochs.

    Without reuse: TorchRL's GAE over each env's row, once per batch (DISC; not once per
    epoch), with the critic that collected it, on the values of
    :func:`~quadrl.objectives.values.batch_values` (one critic pass over the root rows and
    the next rows that differ from the following root: the same numbers as GAE's own two
    passes, in about half the rows). With DISC's batch reuse (``reuse``): the
    batch joins the buffer, and the kept batches get theirs from truncated-IS GAE under the
    current policy and critic (:meth:`BatchReuseBuffer.gather`, Algorithm 1 line 9).

    Returns:
        The samples flattened to ``(M,)`` (``M = N T`` without reuse) and their statistics
        (``reused_batches``: old batches included, with reuse).
    """
    if reuse is None:
        with torch.no_grad():
            gae_in_one_pass(learner.advantage, batch)
        return batch.reshape(-1), {}
    reuse.add(batch)
    data = reuse.gather(learner.loss.actor_network, learner.loss.critic_network)
    return data, {"reused_batches": float(len(data) // batch.numel() - 1)}


def collector_options() -> dict[str, Any]:
    """Options of TorchRL's ``Collector`` that leave out per-step work nothing reads.

    ``track_traj_ids=False``: the collector otherwise numbers every env's trajectory at
    every step (``("collector", "traj_ids")``, a copy and an update per step) for
    ``split_trajs`` and trajectory-aware replay sampling; the loop uses neither (GAE reads
    the done flags, the episode window ``("next", "done")``).
    """
    return {"track_traj_ids": False}


def training_policy(actor: ProbabilisticActor, algo: AlgoConfig) -> TensorDictModule:
    """The collection policy the loop runs: ``"action"`` and ``"action_log_prob"``, and
    the per-dimension log-probabilities only where the loss reads them (DWC's ratios,
    :func:`loss_keys`); no distribution parameters, which nothing after collection reads."""
    return collection_policy(
        actor, distribution_keys=False, per_dimension=keys.LOG_PROB_DIMS in loss_keys(algo)
    )


def loss_keys(algo: AlgoConfig) -> tuple:
    """The keys the configured loss reads: the behaviour policy's per-dimension
    log-probabilities only for DWC (plain PPO's ratio is joint, Eq. 7), ``"is_trace"`` only
    for IS-weighted advantages. Each selected key is gathered for every minibatch."""
    leave_out = set() if algo.dwc.is_weighted_advantage else {IS_TRACE}
    if algo.loss == "clip":
        leave_out.add(keys.LOG_PROB_DIMS)
    return tuple(k for k in LOSS_KEYS if k not in leave_out)


def minibatches(
    algo: AlgoConfig,
    data: TensorDictBase,
    frames: int,
    replay: ReplayBuffer,
    reuse: BatchReuseBuffer | None = None,
) -> tuple[Callable[[], TensorDictBase], int]:
    """A draw of one minibatch from :func:`compute_advantages`' ``data``, and its size.

    Without reuse: ``frames / num_minibatches`` samples without replacement from ``replay``
    (refilled with ``data``); with reuse, DISC's sampler: as many on-policy samples plus as
    many per kept old batch, drawn with replacement
    (:class:`quadrl.objectives.reuse.ReuseSampler`, DISC l. 462-485), so that every epoch
    still has ``num_minibatches`` gradient steps.

    Args:
        algo: the algorithm config. data: ``(M,)`` samples. frames: the collected batch's
            size ``N T``. replay: the loop's buffer. reuse: the reuse buffer, if any.
    """
    # only what the losses read: indexing a minibatch out of every collected key costs more
    data = data.select(*loss_keys(algo), strict=False)
    if reuse is not None:
        sampler = ReuseSampler(data, frames // algo.num_minibatches)
        return sampler.sample, sampler.minibatch_size
    # the keys packed into one (M, K) tensor per dtype: a minibatch is then one
    # index_select per dtype instead of one advanced-indexing call per key (same rows)
    layout = PackedLayout.of(data)
    replay.empty()
    replay.extend(layout.pack(data))
    # the buffer's own storage and sampler, without the ReplayBuffer.sample wrapper (locks,
    # transforms, prefetch): the same indices from the same RNG, a third of the per-call cost
    storage, rb_sampler, size = replay.storage, replay.sampler, replay.batch_size
    stored = storage.get(slice(None))  # a view of the storage's buffer, not a copy

    def sample() -> TensorDictBase:
        index, _info = rb_sampler.sample(storage, size)
        return layout.gather(stored, index)

    return sample, size


def ppo_epochs(
    cfg: TrainConfig,
    sample: Callable[[], TensorDictBase],
    learner: Learner,
    loss_fn: Callable[[TensorDictBase], Any] | None = None,
) -> dict[str, float]:
    """``num_epochs x num_minibatches`` gradient steps of the PPO/DWC loss.

    Each step: a minibatch from ``sample``, the sum of the loss's ``loss_*`` terms, the
    gradient clipped to ``optim.max_grad_norm``, one optimiser step.

    Args:
        cfg: the run's config. sample: :func:`minibatches`' draw. learner: the loss and
            optimiser. loss_fn: computes the loss terms of a minibatch (default
            ``learner.loss``; the ``torch.compile`` d module with ``compile: true``).

    Returns:
        The mean over the steps of every scalar the loss returns and of ``grad_norm`` (the
        norm before clipping), and ``grad_steps``.
    """
    loss_module, optim = learner.loss, learner.optim
    forward: Callable[[TensorDictBase], Any] = loss_module if loss_fn is None else loss_fn
    sums: dict[str, Tensor] = {}
    steps = 0
    params = list(loss_module.parameters())
    max_norm = cfg.optim.max_grad_norm
    for _ in range(cfg.algo.num_epochs):
        for _ in range(cfg.algo.num_minibatches):
            out = forward(sample())
            terms = [v for k, v in out.items() if k.startswith("loss_")]
            loss = sum(terms[1:], terms[0])
            optim.zero_grad(set_to_none=True)
            loss.backward()
            grad_norm = torch.nn.utils.clip_grad_norm_(  # the norm before clipping
                params, max_norm if max_norm is not None else math.inf
            )
            optim.step()
            steps += 1
            # summed on the device: one host sync per iteration, not one per scalar and step
            _accumulate(sums, "grad_norm", grad_norm)
            for k, v in out.items():
                if v.numel() == 1:
                    _accumulate(sums, k, v)
    stats = _to_floats(sums, steps)
    stats["grad_steps"] = float(steps)
    return stats


def _accumulate(sums: dict[str, Tensor], key: str, value: Tensor) -> None:
    value = value.detach().reshape(())
    if key in sums:
        sums[key] += value
    else:
        sums[key] = value.to(torch.float64, copy=True)


def _to_floats(sums: dict[str, Tensor], steps: int) -> dict[str, float]:
    """Means over ``steps`` as Python floats, with a single device-to-host copy."""
    if not sums:
        return {}
    names = list(sums)
    values = (torch.stack([sums[k] for k in names]) / steps).tolist()
    return dict(zip(names, values, strict=True))


def _asdict(cfg: TrainConfig) -> dict[str, Any]:
    return OmegaConf.to_container(OmegaConf.structured(cfg), resolve=True)  # type: ignore[return-value]
