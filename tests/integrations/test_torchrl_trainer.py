"""quadrl's DWC loss, env and SAS inside TorchRL's PPOTrainer: same numbers as quadrl's loop,
Eq. (12) once per batch, exact resume through torchrl.checkpoint."""

from __future__ import annotations

import pytest
import torch
from torchrl.trainers.algorithms import PPOTrainer

from quadrl.envs import QuadrotorAttitudeEnv
from quadrl.integrations.torchrl_trainer import AlphaISUpdate, make_ppo_trainer
from quadrl.objectives import DimensionWiseClipPPOLoss
from quadrl.training.loop import train


class _GradRecorder:
    """Every gradient accumulated into the loss's parameters, before clipping."""

    def __init__(self, loss) -> None:
        self.grads: list[list[torch.Tensor]] = []
        self.params = list(loss.parameters())
        self._seen = 0
        for p in self.params:
            p.register_post_accumulate_grad_hook(self._hook)

    def _hook(self, p: torch.Tensor) -> None:
        if self._seen == 0:
            self.grads.append([])
        self.grads[-1].append(p.grad.detach().clone())
        self._seen = (self._seen + 1) % len(self.params)


@pytest.mark.parametrize("algo", ["ppo_dwc", "ppo_dwc_pd", "ppo"])
def test_one_batch_gives_identical_losses_and_gradients_through_both_paths(
    train_cfg, tmp_path, monkeypatch, algo
):
    # one iteration, one epoch, one minibatch: both paths take exactly one gradient step on
    # the same collected batch; the loss values and every gradient must match bit for bit
    cfg, container = train_cfg(
        f"algo={algo}", "collector.total_frames=2048", "algo.num_epochs=1", "algo.num_minibatches=1"
    )
    recorders: list[_GradRecorder] = []
    import quadrl.training.factory as factory

    real_make_loss = factory.make_loss

    def recording_make_loss(*args, **kwargs):
        loss = real_make_loss(*args, **kwargs)
        recorders.append(_GradRecorder(loss))
        return loss

    with monkeypatch.context() as patch:  # the loop's loss only
        patch.setattr(factory, "make_loss", recording_make_loss)
        result = train(cfg, tmp_path / "loop", container)
    loop_row = result.history[-1]

    trainer = make_ppo_trainer(cfg)
    assert isinstance(trainer, PPOTrainer)
    trainer_rec = _GradRecorder(trainer.loss_module)
    trainer.train()

    (loop_rec,) = recorders
    assert len(loop_rec.grads) == len(trainer_rec.grads) == 1
    for a, b in zip(loop_rec.grads[0], trainer_rec.grads[0], strict=True):
        assert torch.equal(a, b)
    logged = trainer._log_dict
    loss_keys = [k for k in loop_row if k.startswith("loss_")]
    assert loss_keys and ("loss_is" in loss_keys) == algo.startswith("ppo_dwc")
    for key in loss_keys:
        assert float(logged[key][-1]) == loop_row[key], key


def test_several_iterations_end_with_identical_weights_and_alpha(train_cfg, tmp_path):
    # 0.5 s episodes: several finish per batch, so the logged episode statistics compare too
    cfg, container = train_cfg("algo=ppo_dwc_pd", "env.episode_length_s=0.5")
    result = train(cfg, tmp_path, container)
    loop_state = torch.load(result.checkpoint, weights_only=False)["loss"]
    trainer = make_ppo_trainer(cfg)
    trainer.train()
    state = trainer.loss_module.state_dict()
    assert state.keys() == loop_state.keys()
    for key, value in loop_state.items():
        assert torch.equal(state[key], value), key
    assert trainer._modules["alpha_is_update"].last == result.history[-1]["alpha_is"]
    stats = trainer._modules["episode_stats"].window.stats()
    assert stats["return_mean"] == result.history[-1]["return_mean"]


@pytest.mark.parametrize(("target", "factor"), [(1e6, 0.5), (1e-12, 2.0)])
def test_alpha_is_hook_halves_and_doubles_once_per_batch(train_cfg, target, factor):
    # J_IS far below target / k halves alpha_IS, far above k * target doubles it, once per
    # collected batch (16 minibatch steps per batch here), Eq. (12)
    cfg, _ = train_cfg(
        "algo=ppo_dwc", "collector.total_frames=6144", f"algo.dwc.is_target={target}"
    )
    trainer = make_ppo_trainer(cfg)
    hook = trainer._modules["alpha_is_update"]
    assert isinstance(hook, AlphaISUpdate)
    loss = trainer.loss_module
    assert isinstance(loss, DimensionWiseClipPPOLoss)
    seen_j: list[float] = []
    passed: list[float] = []
    loss.register_forward_hook(lambda m, a, out: seen_j.append(float(out["J_IS"])))
    real = loss.update_alpha_is

    def spy(mean_j_is: float) -> float:
        passed.append(mean_j_is)
        return real(mean_j_is)

    loss.update_alpha_is = spy  # type: ignore[method-assign]
    alphas: list[float] = []
    trainer.register_op("post_steps", lambda: alphas.append(float(loss.alpha_is)))
    trainer.train()
    assert alphas == [factor, factor**2, factor**3]
    steps = cfg.algo.num_epochs * cfg.algo.num_minibatches
    assert len(seen_j) == 3 * steps and len(passed) == 3
    for i, mean in enumerate(passed):
        assert mean == pytest.approx(sum(seen_j[i * steps : (i + 1) * steps]) / steps, rel=1e-12)


def test_alpha_is_update_rejects_a_loss_without_it(train_cfg):
    cfg, _ = train_cfg("algo=ppo")
    trainer = make_ppo_trainer(cfg)
    assert "alpha_is_update" not in trainer._modules
    with pytest.raises(TypeError, match="update_alpha_is"):
        AlphaISUpdate(trainer.loss_module)


def _stop_after(trainer, frames: int) -> None:
    def stop() -> None:
        if trainer.collected_frames >= frames:
            trainer.request_stop("test")

    trainer.register_op("post_steps", stop)


@pytest.mark.parametrize("exact", [True, False])
def test_resume_through_torchrl_checkpoint(train_cfg, tmp_path, exact):
    cfg, _ = train_cfg("algo=ppo_dwc_pd", "env.randomize_arm_length=[0.2,0.6]")
    full = make_ppo_trainer(cfg, tmp_path / "full", exact_resume=exact)
    full.train()
    first = make_ppo_trainer(cfg, tmp_path / "cut", exact_resume=exact)
    _stop_after(first, 2 * cfg.collector.frames_per_batch)
    first.train()
    assert first.collected_frames == 2 * cfg.collector.frames_per_batch
    resumed = make_ppo_trainer(cfg, tmp_path / "cut", exact_resume=exact)
    resumed.load_from_file(tmp_path / "cut" / "checkpoints")
    assert resumed.collected_frames == 2 * cfg.collector.frames_per_batch
    resumed.train()
    assert resumed.collected_frames == full.collected_frames == cfg.collector.total_frames
    a, b = full.loss_module.state_dict(), resumed.loss_module.state_dict()
    same = all(torch.equal(a[k], b[k]) for k in a)
    # without quadrl's streams TorchRL restarts the envs mid-episode with other draws
    assert same is exact


@pytest.mark.parametrize(
    ("override", "key"), [("algo.dwc.reuse=true", "algo.dwc.reuse"), ("compile=true", "compile")]
)
def test_loop_only_options_are_refused(train_cfg, override, key):
    from quadrl.config import ConfigError

    cfg, _ = train_cfg("algo=ppo_dwc", override)
    with pytest.raises(ConfigError, match=key):
        make_ppo_trainer(cfg)


def test_both_paths_build_one_learner_for_history_and_an_asymmetric_critic(train_cfg, tmp_path):
    # one builder (quadrl.training.factory.build_learner): options that change the
    # networks' input sizes (a 3-frame observation history, the privileged critic input)
    # build and train the same networks on both paths
    cfg, container = train_cfg(
        "algo=ppo_dwc_pd",
        "env.history=3",
        "env.privileged_critic=true",
        "collector.total_frames=2048",
        "algo.num_epochs=1",
        "algo.num_minibatches=2",
    )
    result = train(cfg, tmp_path / "loop", container)
    trainer = make_ppo_trainer(cfg)
    trainer.train()
    loop_state = torch.load(result.checkpoint, weights_only=False)["loss"]
    state = trainer.loss_module.state_dict()
    assert state.keys() == loop_state.keys()
    for key, value in loop_state.items():
        assert torch.equal(state[key], value), key


def test_exact_resume_state_reads_its_previous_layout(train_cfg):
    # before the env had a state_dict the hook stored env_params / env_rng
    cfg, _ = train_cfg("algo=ppo_dwc_pd", "env.randomize_arm_length=[0.2,0.6]")
    trainer = make_ppo_trainer(cfg)
    hook = trainer._modules["quadrl_streams"]
    saved = hook.state_dict()
    base = trainer.collector.env  # the bare env: the reward sum fused, no transform left
    assert isinstance(base, QuadrotorAttitudeEnv)
    base.reset()  # new draws: the generator and the arm lengths move on
    assert not torch.equal(base.state_dict()["generator"], saved["env"]["generator"])
    env = saved["env"]
    hook.load_state_dict(
        {"carrier": saved["carrier"], "env_params": env["params"], "env_rng": env["generator"]}
    )
    now = base.state_dict()
    assert torch.equal(now["generator"], env["generator"])
    assert all(torch.equal(now["params"][k], v) for k, v in env["params"].items())
    trainer.collector.shutdown()
