"""quadrl's DWC loss, env and SAS inside TorchRL's own ``PPOTrainer`` (torchrl 0.15).

What is per-iteration in PPO-DWC ships as TorchRL trainer hooks:

- :class:`AlphaISUpdate`: Eq. (12) once per collected batch, from the mean ``J_IS`` over
  that batch's minibatches (never per minibatch);
- :class:`AdvantageOncePerBatch`: GAE once per collected batch, before the epochs, as in
  quadrl's loop (``OnPolicyTrainer``'s own GAE hook recomputes it before every epoch);
- :class:`EpisodeStats`: quadrl's logged return / episode length / crash fraction over the
  last ``num_envs`` finished episodes;
- :class:`SelectLossKeys`: only the keys the losses read go into the trainer's replay
  buffer, as in quadrl's loop;
- :class:`ExactResumeState`: the streams that TorchRL's checkpoint leaves out (the
  collector's mid-episode env states, the env's own generator and per-env airframes), so
  that a resumed run continues bit for bit;
- :class:`SyncPolicyWeights`: the collector's policy starts from the loss's actor weights
  when config nodes built them as two instances;
- :class:`DWCHooks`: all of them as one hook for a config node's ``hooks:`` list.

The behaviour policy's per-dimension log-probs are stored at collection time by the
collector's policy, :func:`quadrl.models.collection_policy`. :func:`make_ppo_trainer` wires
everything from a quadrl :class:`~quadrl.config.TrainConfig`; the measured comparison with
quadrl's own loop is in ``docs/architecture.md``.
"""

from __future__ import annotations

import math
import warnings
from pathlib import Path
from typing import Any

import torch
from tensordict import TensorDict, TensorDictBase
from torch import nn
from torchrl.checkpoint import Checkpoint, CheckpointRotation
from torchrl.collectors import Collector
from torchrl.data import LazyTensorStorage, SamplerWithoutReplacement, TensorDictReplayBuffer
from torchrl.objectives.value import GAE
from torchrl.record.loggers import Logger
from torchrl.trainers import Trainer, TrainerHookBase
from torchrl.trainers.algorithms import PPOTrainer
from torchrl.weight_update import NoWeightSyncScheme

from quadrl.config import ConfigError, TrainConfig
from quadrl.envs.factory import collection_env
from quadrl.models import collection_policy
from quadrl.objectives import LOSS_KEYS
from quadrl.objectives.values import gae_in_one_pass
from quadrl.training.episodes import EpisodeWindow
from quadrl.training.factory import build_learner
from quadrl.training.logger import route_torchrl_logging
from quadrl.training.loop import resolve_device
from quadrl.training.state import collector_carrier, load_collector_carrier
from quadrl.training.threads import AUTO, apply_threads

__all__ = [
    "AdvantageOncePerBatch",
    "AlphaISUpdate",
    "EpisodeStats",
    "ExactResumeState",
    "DWCHooks",
    "SelectLossKeys",
    "SyncPolicyWeights",
    "make_ppo_trainer",
    "register_dwc_hooks",
]


class AlphaISUpdate(TrainerHookBase):
    """Eq. (12) once per collected batch, inside any TorchRL ``Trainer``.

    A forward hook on the loss records ``J_IS`` of every minibatch; at ``post_steps`` (after
    all epochs of a batch) :meth:`DimensionWiseClipPPOLoss.update_alpha_is` gets their mean,
    exactly as quadrl's loop does. Recording through the loss's forward works whether the
    trainer calls the loss itself (``PPOTrainer``) or through an ``OptimizationStepper``.
    Logs the new weight as ``alpha_is_updated`` (quadrl's loop logs it as ``alpha_is``).

    Args:
        loss_module: a :class:`~quadrl.objectives.DimensionWiseClipPPOLoss`.

    Attributes:
        last: ``alpha_IS`` after the latest update (``None`` before the first).
    """

    def __init__(self, loss_module: nn.Module | None = None) -> None:
        self.loss_module: nn.Module | None = None
        self._sum = 0.0
        self._count = 0
        self.last: float | None = None
        if loss_module is not None:
            self._bind(loss_module)

    def _bind(self, loss_module: nn.Module) -> None:
        if not callable(getattr(loss_module, "update_alpha_is", None)):
            raise TypeError(
                f"AlphaISUpdate needs a loss with update_alpha_is (DimensionWiseClipPPOLoss), "
                f"got {type(loss_module).__name__}"
            )
        self.loss_module = loss_module
        self._handle = loss_module.register_forward_hook(self._record)

    def _record(self, module: nn.Module, args: Any, out: Any) -> None:
        if not (torch.is_grad_enabled() and module.training):
            return  # evaluation calls of the loss are not part of the iteration
        j_is = out.get("J_IS", None) if isinstance(out, TensorDictBase) else None
        if j_is is not None:
            self._sum += float(j_is)
            self._count += 1

    def __call__(self) -> None:
        if self._count == 0:
            return
        assert self.loss_module is not None
        self.last = float(self.loss_module.update_alpha_is(self._sum / self._count))  # type: ignore[operator]
        self._sum, self._count = 0.0, 0

    def state_dict(self) -> dict[str, Any]:
        # alpha_IS itself is a buffer of the loss (saved with it); this is the partial sum
        return {"sum": self._sum, "count": self._count}

    def load_state_dict(self, state_dict: dict[str, Any]) -> None:
        self._sum = float(state_dict["sum"])
        self._count = int(state_dict["count"])

    def register(self, trainer: Trainer, name: str = "alpha_is_update") -> None:
        if self.loss_module is None:
            self._bind(trainer.loss_module)  # type: ignore[arg-type]
        trainer.register_op("post_steps", self)
        trainer.register_op("post_steps_log", self._log)
        trainer.register_module(name, self)

    def _log(self, batch: TensorDictBase | None = None) -> dict[str, float] | None:
        # "alpha_is" is the loss's own output (the weight used in this batch)
        return None if self.last is None else {"alpha_is_updated": self.last}


class AdvantageOncePerBatch(TrainerHookBase):
    """GAE over the whole collected ``(N, T)`` batch once, before the epochs.

    ``OnPolicyTrainer`` registers its GAE at ``pre_epoch``, recomputing the advantages with
    the critic of each epoch; quadrl's loop (and DISC) compute them once per batch. Build
    the trainer with ``add_gae=False`` and register this hook instead.

    Args:
        value_estimator: a GAE over the critic; ``None`` builds
            ``GAE(gamma, lmbda, average_gae=False)`` over the trainer's
            ``loss_module.critic_network`` at registration.
        gamma: discount (only with ``value_estimator=None``).
        lmbda: GAE lambda (only with ``value_estimator=None``).
    """

    def __init__(
        self, value_estimator: GAE | None = None, gamma: float = 0.99, lmbda: float = 0.95
    ) -> None:
        self.value_estimator = value_estimator
        self.gamma, self.lmbda = float(gamma), float(lmbda)

    def __call__(self, batch: TensorDictBase) -> TensorDictBase:
        assert self.value_estimator is not None, "register the hook on a trainer first"
        with torch.no_grad():  # the values of one critic pass, as in quadrl's loop
            return gae_in_one_pass(self.value_estimator, batch)

    def state_dict(self) -> dict[str, Any]:
        return {}  # the critic is saved with the loss; gamma and lambda are configuration

    def load_state_dict(self, state_dict: dict[str, Any]) -> None:
        return None

    def register(self, trainer: Trainer, name: str = "advantage") -> None:
        if self.value_estimator is None:
            critic = getattr(trainer.loss_module, "critic_network", None)
            if critic is None:
                raise ValueError("AdvantageOncePerBatch needs a loss with a critic_network")
            self.value_estimator = GAE(
                gamma=self.gamma, lmbda=self.lmbda, value_network=critic, average_gae=False
            )
        trainer.register_op("batch_process", self)
        trainer.register_module(name, self)


class EpisodeStats(TrainerHookBase):
    """quadrl's episode statistics (``return_mean``, ``episode_length_mean``,
    ``crash_fraction``) over the last ``size`` finished episodes, logged through the
    trainer's logger at ``pre_steps_log``; the episodes are counted at ``batch_process``,
    before :class:`SelectLossKeys` drops keys. Reuses
    :class:`quadrl.training.episodes.EpisodeWindow`.

    Args:
        size: window length in episodes; ``None``: the collector env's batch size, as
            quadrl's loop (``env.num_envs``).
    """

    def __init__(self, size: int | None = None) -> None:
        self.window = EpisodeWindow(size or 0)
        self._episodes: int | None = None

    def add(self, batch: TensorDictBase) -> TensorDictBase:
        """``batch_process``: count the batch's finished episodes (before any key selection)."""
        self._episodes = self.window.add(batch)
        return batch

    def __call__(self, batch: TensorDictBase | None) -> dict[str, float] | None:
        if self._episodes is None:
            return None
        episodes, self._episodes = self._episodes, None
        return {"episodes": float(episodes), **self.window.stats()}

    def state_dict(self) -> dict[str, Any]:
        return self.window.state_dict()

    def load_state_dict(self, state_dict: dict[str, Any]) -> None:
        self.window.load_state_dict(state_dict)

    def register(self, trainer: Trainer, name: str = "episode_stats") -> None:
        if self.window.size == 0:
            self.window.size = int(trainer.collector.env.batch_size.numel())
        trainer.register_op("batch_process", self.add)
        trainer.register_op("pre_steps_log", self)
        trainer.register_module(name, self)


class SelectLossKeys(TrainerHookBase):
    """``batch_process``: keep only the keys the losses read (quadrl's loop does the same).

    ``OnPolicyTrainer`` copies the batch into its replay buffer before every epoch and
    gathers every key of each minibatch; with the ~30 keys a collected batch holds that
    cost ~10 % of an iteration (docs/architecture.md). Register it after the hooks that
    read the full batch (GAE, :class:`EpisodeStats`); ``("next", "done")`` stays for
    TorchRL's own done-rate log.

    Args:
        extra: more keys to keep (for other logging hooks).
    """

    def __init__(self, extra: tuple = ()) -> None:
        self.keys = (*LOSS_KEYS, ("next", "done"), *extra)

    def __call__(self, batch: TensorDictBase) -> TensorDictBase:
        return batch.select(*self.keys, strict=False)

    def state_dict(self) -> dict[str, Any]:
        return {}

    def load_state_dict(self, state_dict: dict[str, Any]) -> None:
        return None

    def register(self, trainer: Trainer, name: str = "select_loss_keys") -> None:
        trainer.register_op("batch_process", self)


class ExactResumeState(TrainerHookBase):
    """The streams TorchRL's checkpoint does not hold, as one checkpoint component.

    ``Collector.state_dict`` keeps the env transforms' state and the frame counters, not the
    envs' current mid-episode states (the collector's carrier,
    :func:`~quadrl.training.state.collector_carrier`) nor the env's own state
    (:meth:`QuadrotorAttitudeEnv.state_dict`: its generator and per-env parameters,
    resampled at resets under domain randomisation). Without them a resumed run restarts
    every episode and draws other initial states.

    Args:
        collector: the trainer's :class:`~torchrl.collectors.Collector` over a
            :class:`~quadrl.envs.QuadrotorAttitudeEnv` or a ``TransformedEnv`` of one;
            ``None``: the trainer's, at registration.
    """

    def __init__(self, collector: Collector | None = None) -> None:
        self.collector: Any = collector

    def _env(self) -> Any:
        """The collector's :class:`~quadrl.envs.QuadrotorAttitudeEnv`: its env, or the base
        env of its ``TransformedEnv``."""
        env = self.collector.env
        return getattr(env, "base_env", env)

    def state_dict(self) -> dict[str, Any]:
        return {
            "carrier": collector_carrier(self.collector).clone(),
            "env": self._env().state_dict(),
        }

    def load_state_dict(self, state_dict: dict[str, Any]) -> None:
        load_collector_carrier(self.collector, state_dict["carrier"])
        env = state_dict.get("env")
        if env is None:  # written before the env had a state_dict
            env = {"params": state_dict["env_params"], "generator": state_dict["env_rng"]}
        self._env().load_state_dict(env)

    def register(self, trainer: Trainer, name: str = "quadrl_streams") -> None:
        if self.collector is None:
            self.collector = trainer.collector
        trainer.register_module(name, self)


class SyncPolicyWeights(TrainerHookBase):
    """Copy the loss's actor weights into the collector's policy once, at registration.

    When Hydra builds the collector's policy and the loss's actor from one config node,
    they are two instances with different initial weights; TorchRL's ``UpdateWeights``
    syncs them only after the first batch, so the first batch would come from another
    policy than the one the loss starts from (DWC's stored behaviour log-probs stay
    consistent, but the first ratios would be far from 1). Not needed when the collector
    holds the loss's actor itself (:func:`make_ppo_trainer`).
    """

    def __call__(self, trainer: Trainer) -> None:
        actor = trainer.loss_module.actor_network
        trainer.collector.update_policy_weights_(TensorDict.from_module(actor))

    def state_dict(self) -> dict[str, Any]:
        return {}

    def load_state_dict(self, state_dict: dict[str, Any]) -> None:
        return None

    def register(self, trainer: Trainer, name: str = "sync_policy_weights") -> None:
        self(trainer)


class DWCHooks(TrainerHookBase):
    """quadrl's per-iteration hooks as one hook, for a trainer node's ``hooks:`` list.

    Registers, in order: :class:`SyncPolicyWeights`, :class:`AdvantageOncePerBatch` (set
    the trainer's ``add_gae: false``), :class:`AlphaISUpdate` (only for a loss with
    ``update_alpha_is``), :class:`EpisodeStats`, :class:`SelectLossKeys` and, with
    ``exact_resume``, :class:`ExactResumeState`. Each sub-hook checkpoints itself as a
    trainer module.

    Args:
        gamma: discount of the GAE.
        lmbda: GAE lambda.
        exact_resume: register :class:`ExactResumeState`.
    """

    def __init__(self, gamma: float = 0.99, lmbda: float = 0.95, exact_resume: bool = True):
        self.hooks: list[TrainerHookBase] = [
            SyncPolicyWeights(),
            AdvantageOncePerBatch(gamma=gamma, lmbda=lmbda),
            AlphaISUpdate(),
            EpisodeStats(),
            SelectLossKeys(),
        ]
        if exact_resume:
            self.hooks.append(ExactResumeState())

    def state_dict(self) -> dict[str, Any]:
        return {}

    def load_state_dict(self, state_dict: dict[str, Any]) -> None:
        return None

    def register(self, trainer: Trainer, name: str | None = None) -> None:
        is_dwc = callable(getattr(trainer.loss_module, "update_alpha_is", None))
        for hook in self.hooks:
            if isinstance(hook, AlphaISUpdate) and not is_dwc:
                continue
            hook.register(trainer)


def register_dwc_hooks(
    trainer: Trainer, value_estimator: GAE | None = None, exact_resume: bool = True
) -> None:
    """Register quadrl's per-iteration DWC pieces on a TorchRL trainer built with
    ``add_gae=False``: the once-per-batch GAE (if ``value_estimator`` is given), the
    Eq. (12) ``alpha_IS`` update when the loss is DWC, episode statistics, the loss-key
    selection and the exact-resume state (unless ``exact_resume=False``)."""
    if value_estimator is not None:
        AdvantageOncePerBatch(value_estimator).register(trainer)
    if callable(getattr(trainer.loss_module, "update_alpha_is", None)):
        AlphaISUpdate(trainer.loss_module).register(trainer)  # type: ignore[arg-type]
    env = trainer.collector.env
    EpisodeStats(int(env.batch_size.numel())).register(trainer)
    SelectLossKeys().register(trainer)
    if exact_resume:
        ExactResumeState(trainer.collector).register(trainer)  # type: ignore[arg-type]


def make_ppo_trainer(
    cfg: TrainConfig,
    run_dir: str | Path | None = None,
    *,
    logger: Logger | None = None,
    keep_last: int = 2,
    exact_resume: bool = True,
) -> PPOTrainer:
    """A TorchRL ``PPOTrainer`` that trains ``cfg`` as quadrl's loop does.

    Same env (with SAS if enabled), actor, critic, loss (``DimensionWiseClipPPOLoss`` or
    ``ClipPPOLoss``), Adam, minibatch count, gradient clipping and linear learning-rate decay
    as :func:`quadrl.training.loop.train`; GAE once per batch; checkpoints every
    ``cfg.checkpoint.every_iters`` iterations through :mod:`torchrl.checkpoint` into
    ``run_dir/checkpoints`` (when ``run_dir`` is given). Seeds torch with ``cfg.seed``.

    Args:
        cfg: validated quadrl config. ``algo.dwc.reuse`` (batch reuse) and ``compile`` are
            not supported.
        run_dir: where checkpoints go; ``None`` for no checkpoints.
        logger: a TorchRL logger (CSV, wandb, ...); ``None`` logs nothing.
        keep_last: checkpoints kept by the rotation.
        exact_resume: register :class:`ExactResumeState` (without it the checkpoint holds
            only what TorchRL saves by itself).

    Returns:
        The trainer; resume with ``trainer.load_from_file(run_dir / "checkpoints")``, then
        ``trainer.train()``.
    """
    if cfg.algo.loss == "dwc" and cfg.algo.dwc.reuse:
        raise ConfigError(
            "algo.dwc.reuse=True is invalid for the TorchRL trainer path: batch reuse needs "
            "quadrl's loop (quadrl.training.loop.train)"
        )
    if cfg.compile:
        raise ConfigError(
            "compile=True is invalid for the TorchRL trainer path: the trainer calls the loss "
            "module itself (compile is quadrl's loop option)"
        )
    device = resolve_device(cfg.device)
    route_torchrl_logging()
    apply_threads(cfg.torch_threads)
    torch.manual_seed(cfg.seed)
    learner = build_learner(cfg, device)  # the loop's env, networks, loss, GAE and Adam
    env, actor, loss_module, optim = learner.env, learner.actor, learner.loss, learner.optim
    fpb = cfg.collector.frames_per_batch
    n_iters = max(1, math.ceil(cfg.collector.total_frames / fpb))
    scheduler = None
    if cfg.optim.anneal_lr:
        # the same expression as quadrl's loop: lr * (1 - iteration / n_iters)
        scheduler = torch.optim.lr_scheduler.LambdaLR(optim, lambda it: 1.0 - it / n_iters)
    collector = Collector(
        collection_env(env),  # the bare env when every transform is fused, as in the loop
        collection_policy(actor),
        frames_per_batch=fpb,
        total_frames=n_iters * fpb,
        split_trajs=False,
        device=device,
        auto_register_policy_transforms=False,
        # the collector's policy holds the loss's actor itself: nothing to copy
        weight_sync_schemes={"policy": NoWeightSyncScheme()},
    )
    replay = TensorDictReplayBuffer(
        storage=LazyTensorStorage(fpb, device=device),
        sampler=SamplerWithoutReplacement(),
        batch_size=fpb // cfg.algo.num_minibatches,
    )
    checkpoint = rotation = None
    every = cfg.checkpoint.every_iters * fpb
    if run_dir is not None:
        checkpoint = Checkpoint()
        rotation = CheckpointRotation(Path(run_dir) / "checkpoints", keep_last=keep_last)
    with warnings.catch_warnings():
        # PPOTrainer's own notices (prototype status, its hook stages to be renamed)
        warnings.filterwarnings("ignore", message=".*experimental/prototype.*")
        warnings.filterwarnings("ignore", message=".*hook stage will be replaced.*")
        trainer = PPOTrainer(
            collector=collector,
            total_frames=n_iters * fpb,
            frame_skip=1,
            optim_steps_per_batch=None,  # one pass over the replay buffer per epoch
            loss_module=loss_module,
            optimizer=optim,
            lr_scheduler=scheduler,
            logger=logger,
            clip_grad_norm=True,
            clip_norm=cfg.optim.max_grad_norm,
            progress_bar=cfg.progress,
            # the Trainer saves when more than this many frames passed since the last save
            save_trainer_interval=every - 1,
            log_interval=cfg.logger.log_every * fpb - 1,
            checkpoint=checkpoint,
            checkpoint_rotation=rotation,
            num_epochs=cfg.algo.num_epochs,
            replay_buffer=replay,
            add_gae=False,
            telemetry="minimal",
            weight_update_map={"policy": "loss_module.actor_network"},
            log_rewards=False,
        )
    register_dwc_hooks(trainer, learner.advantage, exact_resume=exact_resume)
    # quadrl's loop empties its buffer before each batch, which drops the sampler's
    # prefetched permutation: doing the same keeps both paths on one RNG stream
    trainer.register_op("batch_process", _EmptyReplay(replay))
    if cfg.torch_threads == AUTO:  # as quadrl's loop: re-read the idle cores every batch
        trainer.register_op("post_steps", lambda: apply_threads(AUTO))
    return trainer


class _EmptyReplay:
    def __init__(self, replay: TensorDictReplayBuffer) -> None:
        self.replay = replay

    def __call__(self, batch: TensorDictBase) -> TensorDictBase:
        self.replay.empty()
        return batch
