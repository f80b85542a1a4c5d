"""Helpers to compose training configs through Hydra's compose API, and a recorder of
what the training loop hands to its loss (see :func:`record_training`)."""

from __future__ import annotations

import copy
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import pytest
import torch
from hydra import compose, initialize_config_dir
from tensordict import TensorDictBase

import quadrl.training.factory as factory
import quadrl.training.loop as loop
from quadrl.config import register_configs

CONF_DIR = str(Path(__file__).resolve().parents[2] / "conf")
TINY = [
    "logger=csv",
    "progress=false",
    "eval.enabled=false",
    "env.num_envs=64",
    "collector.frames_per_batch=2048",
    "collector.total_frames=8192",
    "checkpoint.every_iters=1",
    "torch_threads=1",
]


@pytest.fixture
def tiny() -> list[str]:
    """Overrides for a tiny, fast, deterministic run."""
    return list(TINY)


@pytest.fixture
def compose_cfg():
    register_configs()

    def _compose(*overrides: str):
        with initialize_config_dir(config_dir=CONF_DIR, version_base="1.3"):
            return compose("config", overrides=list(overrides))

    return _compose


# What the loop hands to its loss.
# :func:`record_training` wraps two public seams of the loop (the collector class of
# :mod:`quadrl.training.loop` and :func:`quadrl.training.factory.make_loss`) so that a test
# sees, per iteration, the batch as collected, a copy of the critic as it was when that batch
# arrived, and every tensordict the loss module was called with (plus the loss module's
# ``alpha_IS`` at that call and what the call returned). Tests then recompute the quantities
# the loop should have handed over from those references (TorchRL's GAE per env row, Eq. 12)
# and compare.


@dataclass
class LossCall:
    """One call of the loss module during training."""

    iteration: int  # 0-based index of the collected batch it belongs to
    td: TensorDictBase  # the minibatch as the loss received it (detached copy)
    alpha_is: float | None  # the loss module's alpha_IS when called (DWC only)
    out: TensorDictBase | None = None  # what the call returned (detached copy)


@dataclass
class Recording:
    batches: list[TensorDictBase] = field(default_factory=list)
    critics: list[torch.nn.Module] = field(default_factory=list)
    calls: list[LossCall] = field(default_factory=list)
    loss_module: Any = None
    initial_loss: Any = None  # a copy of the loss module (and its networks) before training
    critic: Any = None

    def calls_of(self, iteration: int) -> list[LossCall]:
        return [c for c in self.calls if c.iteration == iteration]


def record_training(monkeypatch) -> Recording:
    """Patch the loop so that the next :func:`~quadrl.training.loop.train` is recorded."""
    rec = Recording()
    make_loss = factory.make_loss

    def recording_make_loss(algo, actor, critic):
        module = make_loss(algo, actor, critic)
        rec.loss_module, rec.critic = module, critic
        rec.initial_loss = copy.deepcopy(module)

        def pre(mod, args):
            alpha = getattr(mod, "alpha_is", None)
            rec.calls.append(
                LossCall(
                    len(rec.batches) - 1,
                    args[0].detach().clone(),
                    None if alpha is None else float(alpha),
                )
            )

        def post(mod, args, out):
            rec.calls[-1].out = out.detach().clone()

        module.register_forward_pre_hook(pre)
        module.register_forward_hook(post)
        return module

    class RecordingCollector(loop.Collector):
        def __iter__(self):
            for batch in super().__iter__():
                rec.batches.append(batch.detach().clone())
                rec.critics.append(copy.deepcopy(rec.critic))
                yield batch

    monkeypatch.setattr(factory, "make_loss", recording_make_loss)
    monkeypatch.setattr(loop, "Collector", RecordingCollector)
    return rec


@pytest.fixture
def recorder(monkeypatch):
    """The next ``train()`` in this test is recorded; see :func:`record_training`."""
    return record_training(monkeypatch)
