"""The training loop: TorchRL Collector -> GAE -> ReplayBuffer minibatches -> PPO/DWC update.

A thin wiring of TorchRL pieces that reads top to bottom (CleanRL style) rather than
TorchRL's ``Trainer``: the loop needs a once-per-iteration ``alpha_IS`` update, exact resume
(collector carrier, RNG streams) and atomic checkpoints, which the Trainer's hooks and its
own checkpointing would only wrap.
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
from tensordict import TensorDict
from torch import Tensor
from torchrl.collectors import Collector
from torchrl.data import LazyTensorStorage, ReplayBuffer, SamplerWithoutReplacement
from torchrl.objectives.value import GAE
from tqdm.auto import tqdm

from quadrl import keys
from quadrl.config import ConfigError, TrainConfig
from quadrl.errors import CheckpointError
from quadrl.models import build_actor, build_critic, collection_policy, input_dims
from quadrl.objectives import ON_POLICY
from quadrl.objectives.loss import IS_TRACE
from quadrl.training.checkpoint import CHECKPOINT_NAME, load_checkpoint, save_checkpoint
from quadrl.training.factory import make_env, make_loss, model_kwargs
from quadrl.training.guard import check_finite
from quadrl.training.logger import RunLogger, route_torchrl_logging, truncate_csv
from quadrl.training.schedule import LinearDecay
from quadrl.training.threads import AUTO, apply_threads
from quadrl.transforms.normalization import observation_norm_state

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
    device = torch.device(name)
    if device.type == "cuda" and not torch.cuda.is_available():
        raise ConfigError(f"device={name!r} is invalid: CUDA is not available on this machine")
    return device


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

    payload = load_checkpoint(cfg.resume, map_location=device) if cfg.resume else None
    env = make_env(cfg.env, cfg.sas, device, seed=cfg.seed, gamma=cfg.algo.gamma)
    obs_dim, privileged_dim = input_dims(env)
    actor = build_actor(env.action_spec, obs_dim, **model_kwargs(cfg.model)).to(device)
    critic = build_critic(
        obs_dim,
        hidden=cfg.model.hidden,
        depth=cfg.model.depth,
        init=cfg.model.init,
        privileged_dim=privileged_dim,
    ).to(device)
    loss_module = make_loss(cfg.algo, actor, critic)
    # without vmap: two plain critic calls (obs, next obs) cost half of the vmapped one on CPU
    advantage = GAE(
        gamma=cfg.algo.gamma,
        lmbda=cfg.algo.lmbda,
        value_network=critic,
        average_gae=False,
        deactivate_vmap=True,
    )
    optim = torch.optim.Adam(loss_module.parameters(), lr=cfg.optim.lr, eps=cfg.optim.eps)

    fpb = cfg.collector.frames_per_batch
    n_iters = max(1, math.ceil(cfg.collector.total_frames / fpb))
    iteration, frames, wandb_id = 0, 0, None
    schedule = LinearDecay(0, cfg.optim.lr, n_iters)
    saved_iteration: int | None = None  # the last checkpoint on disk (divergence keeps it)
    if payload is not None:
        try:
            loss_module.load_state_dict(payload["loss"])
            optim.load_state_dict(payload["optimizer"])
            iteration, frames = int(payload["iteration"]), int(payload["frames"])
        except (KeyError, RuntimeError, ValueError, TypeError) as err:
            msg = " ".join(str(err).split())[:300]
            raise CheckpointError(
                f"checkpoint {cfg.resume} does not match its config: {msg}"
            ) from None
        saved_iteration = iteration
        wandb_id = payload.get("wandb_id")
        n_old = math.ceil(int(payload["config"]["collector"]["total_frames"]) / fpb)
        schedule = LinearDecay.from_checkpoint(payload, cfg.optim.lr, n_old)
        schedule = schedule.extended(iteration, n_iters)  # continuous on a larger budget
        truncate_csv(run_dir, frames)
    if iteration >= n_iters:
        raise ConfigError(
            f"resume={cfg.resume!r} is invalid: that run already finished its {n_iters} iterations"
        )

    # compile: the loss (AOTAutograd compiles its backward with it) and, through the
    # Collector's own option, the policy; measured slower on CPU (docs/benchmarks.md)
    loss_fn = torch.compile(loss_module) if cfg.compile else loss_module
    collector = Collector(
        env,
        collection_policy(actor),
        compile_policy=True if cfg.compile else None,
        frames_per_batch=fpb,
        total_frames=(n_iters - iteration) * fpb,
        split_trajs=False,
        device=device,
        auto_register_policy_transforms=False,
    )
    if payload is not None:
        try:
            _restore_streams(collector, env, payload)
        except (KeyError, RuntimeError, ValueError, TypeError) as err:
            collector.shutdown()
            msg = " ".join(str(err).split())[:300]
            raise CheckpointError(
                f"checkpoint {cfg.resume} does not match its config: {msg}"
            ) from None

    replay = ReplayBuffer(
        storage=LazyTensorStorage(fpb, device=device),
        sampler=SamplerWithoutReplacement(),
        batch_size=fpb // cfg.algo.num_minibatches,
    )
    reuse = None
    if cfg.algo.loss == "dwc" and cfg.algo.dwc.reuse:
        from quadrl.objectives import BatchReuseBuffer

        reuse = BatchReuseBuffer(
            capacity=cfg.algo.dwc.reuse_capacity,
            max_ratio_deviation=cfg.algo.dwc.reuse_max_deviation,
            gamma=cfg.algo.gamma,
            lmbda=cfg.algo.lmbda,
        )
    evaluator = None
    if cfg.eval.convergence_every > 0:
        from quadrl.training.convergence import ConvergenceEvaluator

        evaluator = ConvergenceEvaluator(
            cfg.env, cfg.sas, cfg.eval.convergence_starts, cfg.eval.convergence_seed, device
        )
    logger = RunLogger(
        cfg.logger,
        run_dir,
        run_dir.name,
        {**(config_container or {}), "variant": cfg.variant},
        wandb_id,
    )
    ckpt_path = run_dir / CHECKPOINT_NAME
    history: list[dict[str, float]] = []
    episodes = EpisodeWindow(cfg.env.num_envs)
    if payload is not None:
        episodes.returns, episodes.lengths, episodes.crashed = payload["episodes"]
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
            stats = _update(cfg, batch, advantage, loss_module, optim, replay, reuse, loss_fn)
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
                payload = _payload(
                    cfg,
                    config_container,
                    loss_module,
                    optim,
                    collector,
                    env,
                    actor,
                    iteration,
                    frames,
                    logger.wandb_id,
                    episodes,
                )
                payload["lr_schedule"] = schedule.state()
                save_checkpoint(ckpt_path, payload)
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


_LOSS_KEYS = (
    keys.OBSERVATION,
    keys.PRIVILEGED,  # asymmetric critic only (select is not strict)
    "action",
    "action_log_prob",
    keys.LOG_PROB_DIMS,
    "advantage",
    "value_target",
    "state_value",
    ON_POLICY,
    IS_TRACE,
)


def _update(
    cfg: TrainConfig, batch, advantage, loss_module, optim, replay, reuse=None, loss_fn=None
) -> dict[str, float]:
    """One iteration's PPO/DWC update on a collected ``(N, T)`` batch.

    ``loss_fn`` computes the loss terms of a minibatch (default ``loss_module``; the
    ``torch.compile`` d module with ``compile: true``).

    With DISC's batch reuse (``reuse`` a :class:`BatchReuseBuffer`), every epoch still has
    ``num_minibatches`` gradient steps; each minibatch holds ``frames_per_batch /
    num_minibatches`` samples of this batch plus as many per kept old batch, drawn with
    replacement (:class:`quadrl.objectives.reuse.ReuseSampler`, DISC l. 462-485).
    """
    extra: dict[str, float] = {}
    sampler = None
    if reuse is None:
        with torch.no_grad():
            advantage(batch)
        data = batch.reshape(-1)
    else:
        from quadrl.objectives.reuse import ReuseSampler

        reuse.add(batch)
        data = reuse.gather(loss_module.actor_network, loss_module.critic_network)
        extra["reused_batches"] = float(len(data) // batch.numel() - 1)
    loss_keys = _LOSS_KEYS if cfg.algo.dwc.is_weighted_advantage else _LOSS_KEYS[:-1]
    # only what the losses read: indexing a minibatch out of every collected key costs more
    data = data.select(*loss_keys, strict=False)
    storage, rb_sampler, size = replay.storage, replay.sampler, replay.batch_size
    if reuse is not None:
        sampler = ReuseSampler(data, batch.numel() // cfg.algo.num_minibatches)
    else:
        replay.empty()
        replay.extend(data)
        # the buffer's own storage and sampler, without the ReplayBuffer.sample wrapper
        # (locks, transforms, prefetch): the same indices from the same RNG, a third of the
        # per-call cost
    minibatches = cfg.algo.num_minibatches
    sums: dict[str, Tensor] = {}
    steps = 0
    params = list(loss_module.parameters())
    max_norm = cfg.optim.max_grad_norm
    for _ in range(cfg.algo.num_epochs):
        for _ in range(minibatches):
            if sampler is not None:
                minibatch = sampler.sample()
            else:
                index, _info = rb_sampler.sample(storage, size)
                minibatch = storage.get(index)
            out = (loss_module if loss_fn is None else loss_fn)(minibatch)
            loss = sum(v for k, v in out.items() if k.startswith("loss_"))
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
    stats = _to_floats(sums, steps) | extra
    stats["grad_steps"] = float(steps)
    stats["minibatch_size"] = float(
        sampler.minibatch_size if sampler is not None else replay.batch_size
    )
    if cfg.algo.loss == "dwc" and math.isfinite(stats.get("J_IS", math.nan)):  # NaN: guard stops
        stats["alpha_is"] = float(loss_module.update_alpha_is(stats["J_IS"]))  # Eq. 12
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


class EpisodeWindow:
    """Statistics of the most recent ``size`` finished episodes.

    Episodes of a batched env end in waves (all truncate together) with crashes trickling
    in between, so a per-iteration mean swings between "all episodes" and "a few crashes";
    a window over the last ``size`` episodes (default: one per env) gives a steady curve.
    """

    def __init__(self, size: int) -> None:
        self.size = size
        self.returns = torch.empty(0)
        self.lengths = torch.empty(0)
        self.crashed = torch.empty(0)

    def add(self, batch) -> int:
        done = batch.get(("next", "done")).squeeze(-1)
        if not bool(done.any()):
            return 0
        # time-major order so that the window keeps the most recent episodes
        done_t = done.transpose(0, 1)

        def pick(key):
            return batch.get(("next", key)).squeeze(-1).transpose(0, 1)[done_t].float().cpu()

        self.returns = torch.cat((self.returns, pick("episode_reward")))[-self.size :]
        self.lengths = torch.cat((self.lengths, pick("step_count")))[-self.size :]
        self.crashed = torch.cat((self.crashed, pick("terminated")))[-self.size :]
        return int(done.sum())

    def stats(self) -> dict[str, float]:
        if self.returns.numel() == 0:
            return {}
        return {
            "return_mean": float(self.returns.mean()),
            "episode_length_mean": float(self.lengths.mean()),
            "crash_fraction": float(self.crashed.mean()),
        }


def _payload(
    cfg,
    config_container,
    loss_module,
    optim,
    collector,
    env,
    actor,
    iteration,
    frames,
    wandb_id,
    episodes: EpisodeWindow,
) -> dict[str, Any]:
    base = env.base_env
    return {
        "config": config_container if config_container is not None else _asdict(cfg),
        "variant": cfg.variant,
        "loss": loss_module.state_dict(),
        "actor": actor.state_dict(),
        "optimizer": optim.state_dict(),
        "iteration": iteration,
        "frames": frames,
        "wandb_id": wandb_id,
        # streams needed to continue exactly where an uninterrupted run would
        "carrier": collector._carrier.clone(),  # the envs' current (mid-episode) states
        "env_transform": env.transform.state_dict(),
        "env_params": {k: v.clone() for k, v in base._param_tensors.items()},
        "env_rng": base._generator.get_state(),
        "torch_rng": torch.get_rng_state(),
        "episodes": (episodes.returns, episodes.lengths, episodes.crashed),
        # plain-tensor copy of the observation normalisation (docs/training.md)
        "obs_norm": observation_norm_state(env.transform),
        "cuda_rng": torch.cuda.get_rng_state_all() if torch.cuda.is_available() else None,
    }


def _restore_streams(collector, env, payload) -> None:
    base = env.base_env
    carrier: TensorDict = payload["carrier"]
    collector._carrier.update(carrier.to(collector._carrier.device))
    env.transform.load_state_dict(payload["env_transform"])
    base._param_tensors.update({k: v.to(base.device) for k, v in payload["env_params"].items()})
    base._refresh_coefficients()
    base._generator.set_state(payload["env_rng"])
    torch.set_rng_state(payload["torch_rng"])
    if payload.get("cuda_rng") is not None and torch.cuda.is_available():
        torch.cuda.set_rng_state_all(payload["cuda_rng"])


def _asdict(cfg: TrainConfig) -> dict[str, Any]:
    from omegaconf import OmegaConf

    return OmegaConf.to_container(OmegaConf.structured(cfg), resolve=True)  # type: ignore[return-value]
