"""A training run's resumable state in one object (Brax's ``TrainingState``).

:class:`TrainState` is a snapshot, taken between two iterations, of everything that decides
the rest of a run: the weights, the optimiser, the loss's own state (DWC's ``alpha_IS``),
the learning-rate schedule, DISC's batch-reuse buffer, the env (its generator and per-env
parameters), the env transforms (normalisation statistics, observation history), the
collector's carried tensordict (every env mid-episode, non-ideal model state included),
torch's RNG streams, the episode window of the logged statistics, the counters and the
wandb run id. :meth:`TrainState.capture` takes it from the live objects,
:meth:`TrainState.restore` puts it back, and :meth:`TrainState.payload` /
:meth:`TrainState.from_payload` are its checkpoint file (``docs/architecture.md``,
"Training state and resume").
"""

from __future__ import annotations

import copy
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import torch
from tensordict import TensorDict, TensorDictBase
from torchrl.collectors import Collector

from quadrl.checkpoint import CHECKPOINT_FORMAT, check_format, load_checkpoint, save_checkpoint
from quadrl.errors import CheckpointError
from quadrl.objectives import BatchReuseBuffer
from quadrl.training.episodes import EpisodeWindow
from quadrl.training.factory import Learner
from quadrl.training.schedule import LinearDecay
from quadrl.transforms.normalization import observation_norm_state


def collector_carrier(collector: Collector) -> TensorDictBase:
    """The tensordict a TorchRL ``Collector`` carries from one batch to the next: every
    env's current state (mid-episode), from which the next batch continues.

    TorchRL 0.15 has no public access to it: ``Collector.state_dict`` holds the frame
    counters and the transforms' state, and ``Collector.load_state_dict`` starts fresh
    trajectories ("runtime environment state is not generally serializable"). For
    quadrl's env the carrier is plain tensors, so it is saved as it is. This function and
    :func:`load_collector_carrier` are the only readers of the private attribute.
    """
    return collector._carrier


def load_collector_carrier(collector: Collector, carrier: TensorDictBase | dict) -> None:
    """Write ``carrier`` (a :func:`collector_carrier` copy, e.g. from a checkpoint) into the
    collector's carried tensordict, so that its next batch continues those episodes.

    Only the entries this collector carries are written: a checkpoint of an older quadrl
    also holds ``("collector", "traj_ids")`` and the policy's ``"loc"`` / ``"scale"``,
    which the training collector no longer writes (the policy's outputs are rewritten
    before anything reads them)."""
    if not isinstance(carrier, TensorDictBase):
        carrier = TensorDict(carrier)
    current = collector._carrier
    carried = carrier.select(*current.keys(True, True), strict=False)
    current.update(carried.to(current.device))


# what a checkpoint needs to resume, by format; format 1: quadrl before TrainState
_RESUME_KEYS = {
    1: ("carrier", "env_transform", "env_params", "env_rng", "torch_rng", "episodes"),
    2: ("carrier", "env_transform", "env", "torch_rng", "episodes"),
}
_COMMON_KEYS = ("config", "iteration", "frames", "actor", "loss", "optimizer")


@dataclass
class TrainState:
    """Everything a resume needs to continue exactly as the uninterrupted run would.

    Attributes:
        config: the run's resolved config (plain containers).
        variant: the variant trained, e.g. ``ppo_dwc_pd-param_iii``.
        iteration: iterations done. frames: frames collected.
        actor: the actor's ``state_dict`` (what evaluation loads).
        loss: the loss module's ``state_dict``: actor, critic and buffers such as DWC's
            ``alpha_IS`` (Eq. 12).
        optimizer: the optimiser's ``state_dict``.
        lr_schedule: :meth:`LinearDecay.state` (None: a checkpoint from before schedules
            were stored; the plain decay is used).
        env: :meth:`QuadrotorAttitudeEnv.state_dict`: its generator and per-env parameters.
        env_transform: the env transforms' ``state_dict`` (normalisation statistics,
            ``CatFrames`` history, the tracked return of reward scaling).
        carrier: :func:`collector_carrier`: every env's mid-episode state (attitude,
            rates, step count, episode reward, rotor speeds, delay line, sensor bias,
            disturbance torque).
        episodes: :meth:`EpisodeWindow.state_dict` of the logged episode statistics.
        reuse: :meth:`BatchReuseBuffer.state_dict` with DISC's batch reuse, else None
            (and None in format-1 checkpoints, which did not store it).
        torch_rng: torch's CPU RNG state (policy sampling, minibatch order).
        cuda_rng: every CUDA device's RNG state, None without CUDA.
        wandb_id: the wandb run a resume continues (None without wandb).
        obs_norm: plain-tensor copy of the observation normalisation, for evaluation and
            export (:func:`~quadrl.transforms.normalization.observation_norm_state`);
            not read on resume (``env_transform`` holds the same statistics).
    """

    config: dict[str, Any]
    variant: str
    iteration: int
    frames: int
    actor: dict[str, Any]
    loss: dict[str, Any]
    optimizer: dict[str, Any]
    lr_schedule: list[float] | None
    env: dict[str, Any]
    env_transform: dict[str, Any]
    carrier: TensorDictBase
    episodes: dict[str, Any]
    reuse: dict[str, Any] | None
    torch_rng: torch.Tensor
    cuda_rng: list[torch.Tensor] | None
    wandb_id: str | None
    obs_norm: dict[str, Any] | None

    @classmethod
    def capture(
        cls,
        *,
        config: dict[str, Any],
        variant: str,
        iteration: int,
        frames: int,
        learner: Learner,
        collector: Collector,
        schedule: LinearDecay,
        episodes: EpisodeWindow,
        reuse: BatchReuseBuffer | None,
        wandb_id: str | None,
    ) -> TrainState:
        """A snapshot of the live objects between two iterations (copies: training on
        does not change it)."""
        env = learner.env
        return cls(
            config=config,
            variant=variant,
            iteration=int(iteration),
            frames=int(frames),
            actor=copy.deepcopy(learner.actor.state_dict()),
            loss=copy.deepcopy(learner.loss.state_dict()),
            optimizer=copy.deepcopy(learner.optim.state_dict()),
            lr_schedule=schedule.state(),
            env=env.base_env.state_dict(),
            env_transform=copy.deepcopy(env.transform.state_dict()),
            carrier=collector_carrier(collector).clone(),
            episodes=episodes.state_dict(),  # replaced, never written into, by the window
            reuse=None if reuse is None else reuse.state_dict(),  # stored batches: never written
            torch_rng=torch.get_rng_state(),
            cuda_rng=torch.cuda.get_rng_state_all() if torch.cuda.is_available() else None,
            wandb_id=wandb_id,
            obs_norm=observation_norm_state(env.transform),
        )

    def restore(
        self,
        *,
        learner: Learner,
        collector: Collector,
        episodes: EpisodeWindow,
        reuse: BatchReuseBuffer | None,
    ) -> None:
        """Put this state into live objects built from the same config (the collector
        already started: its first reset is overwritten). The counters and the schedule
        are read by the caller (:attr:`iteration`, :attr:`frames`, :meth:`schedule`).

        Raises:
            KeyError, RuntimeError, ValueError, TypeError: a part does not fit its object
                (another config); the message names the part where torch's does not.
        """
        learner.loss.load_state_dict(self.loss)  # the actor's weights are the loss's
        learner.optim.load_state_dict(self.optimizer)
        load_collector_carrier(collector, self.carrier)
        learner.env.transform.load_state_dict(self.env_transform)
        learner.env.base_env.load_state_dict(self.env)
        episodes.load_state_dict(self.episodes)
        if self.reuse is not None:
            if reuse is None:
                raise ValueError("the checkpoint holds a batch-reuse buffer: algo.dwc.reuse is off")
            reuse.load_state_dict(self.reuse)
        # RNG states are CPU byte tensors; a checkpoint loaded onto a GPU moved them there
        torch.set_rng_state(self.torch_rng.cpu())
        if self.cuda_rng is not None and torch.cuda.is_available():
            torch.cuda.set_rng_state_all([s.cpu() for s in self.cuda_rng])

    def schedule(self, lr: float, end: int) -> LinearDecay:
        """The stored learning-rate schedule, or the plain decay of ``lr`` to 0 at the
        stored run's last iteration ``end`` where none was stored."""
        return LinearDecay.from_state(self.lr_schedule, lr, end)

    def payload(self) -> dict[str, Any]:
        """The checkpoint's contents (format :data:`CHECKPOINT_FORMAT`): one entry per
        attribute, plus ``"format"``."""
        return {"format": CHECKPOINT_FORMAT, **{k: getattr(self, k) for k in _FIELDS}}

    @classmethod
    def from_payload(cls, payload: dict[str, Any], source: str | Path = "checkpoint") -> TrainState:
        """The state in a checkpoint's contents (format 1 or 2).

        Raises:
            CheckpointError: a newer format, or a part a resume needs is missing (one line
                naming them).
        """
        fmt = check_format(payload, source)
        needed = _COMMON_KEYS + _RESUME_KEYS[fmt]
        missing = [k for k in needed if k not in payload]
        if missing:
            raise CheckpointError(f"checkpoint {source} cannot be resumed: it lacks {missing}")
        values: dict[str, Any] = {k: payload.get(k) for k in _FIELDS}
        if fmt == 1:  # the env's state and the episode window under their old names
            values["env"] = {"params": payload["env_params"], "generator": payload["env_rng"]}
            returns, lengths, crashed = payload["episodes"]
            values["episodes"] = {"returns": returns, "lengths": lengths, "crashed": crashed}
        values["variant"] = payload.get("variant", "")
        values["iteration"], values["frames"] = int(payload["iteration"]), int(payload["frames"])
        return cls(**values)

    def save(self, path: str | Path) -> Path:
        """Write the checkpoint atomically (:func:`save_checkpoint`)."""
        return save_checkpoint(path, self.payload())

    @classmethod
    def load(cls, path: str | Path, map_location: str | torch.device = "cpu") -> TrainState:
        """Read a checkpoint (file or run dir) to resume from.

        Raises:
            CheckpointError: missing, unreadable, of a newer format, or not resumable.
        """
        return cls.from_payload(load_checkpoint(path, map_location=map_location), path)


_FIELDS = tuple(TrainState.__dataclass_fields__)
