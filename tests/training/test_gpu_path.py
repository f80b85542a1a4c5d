"""The CUDA path: training on the device, and no host sync in the per-step path.

``gpu``-marked tests skip without a CUDA device; ``scripts/gpu_check.py`` runs them on one.
"""

from __future__ import annotations

import pytest
import torch
from tensordict.nn import set_interaction_type
from torchrl.envs.utils import ExplorationType

from quadrl.envs.factory import collection_env, make_env
from quadrl.models import build_actor, build_critic, collection_policy
from quadrl.training.factory import make_loss
from quadrl.training.loop import train
from quadrl.training.run import prepare


@pytest.mark.gpu
@pytest.mark.parametrize("algo", ["ppo", "ppo_dwc_pd"])
def test_training_runs_on_cuda(cuda_device, compose_cfg, tiny, tmp_path, algo):
    typed, container, _ = prepare(compose_cfg(*tiny, f"algo={algo}", "device=cuda"))
    result = train(typed, tmp_path, container, max_iterations=2)
    assert result.iterations == 2
    assert all(torch.isfinite(torch.tensor(r["loss_objective"])) for r in result.history)


@pytest.mark.gpu
def test_no_host_sync_in_env_step_policy_and_minibatch_update(cuda_device, compose_cfg, tiny):
    typed, _, _ = prepare(compose_cfg(*tiny, "algo=ppo_dwc_pd", "device=cuda"))
    env = make_env(typed.env, typed.sas, cuda_device, seed=0)
    actor = build_actor(env.action_spec).to(cuda_device)
    critic = build_critic().to(cuda_device)
    loss_module = make_loss(typed.algo, actor, critic)
    policy = collection_policy(actor)
    optim = torch.optim.Adam(loss_module.parameters(), lr=1e-4)
    base = env.base_env
    bare = collection_env(env)  # what the training collector steps
    assert bare is base
    with torch.no_grad(), set_interaction_type(ExplorationType.RANDOM):
        td = policy(env.reset())
        carrier = bare.reset()  # TorchRL's reset checks its done flags on the host
        batch = env.rollout(8, policy, break_when_any_done=False).reshape(-1)
    batch.set("advantage", torch.randn(batch.shape[0], 1, device=cuda_device))
    batch.set("value_target", torch.randn(batch.shape[0], 1, device=cuda_device))
    torch.cuda.synchronize()
    torch.cuda.set_sync_debug_mode("error")  # any device-to-host sync raises
    try:
        with torch.no_grad(), set_interaction_type(ExplorationType.RANDOM):
            for _ in range(3):  # quadrl's per-step work: policy, fused SAS law, physics
                td = policy(td)
                td = base._step(td).update(td.select("action"))
            for _ in range(3):  # and TorchRL's step around it, with quadrl's reset merge
                _, carrier = bare.step_and_maybe_reset(policy(carrier))
        out = loss_module(batch)  # one minibatch: loss, backward, clip, Adam
        total = sum(v for k, v in out.items() if k.startswith("loss_"))
        optim.zero_grad(set_to_none=True)
        total.backward()
        torch.nn.utils.clip_grad_norm_(list(loss_module.parameters()), 0.5)
        optim.step()
    finally:
        torch.cuda.set_sync_debug_mode("default")
    base.check_actions()  # the deferred finiteness check passes for finite actions
    bad = td.clone().set("action", torch.full_like(td["action"], float("nan")))
    base._step(bad)
    with pytest.raises(ValueError, match="NaN or inf"):
        base.check_actions()


@pytest.mark.gpu
def test_a_cuda_run_resumes_from_its_checkpoint(cuda_device, compose_cfg, tiny, tmp_path):
    # the checkpoint is loaded onto the device: the RNG states, the env generator and the
    # episode window must come back to the CPU where torch and the window need them
    overrides = [*tiny, "algo=ppo_dwc_pd", "device=cuda", "env.episode_length_s=0.5"]
    typed, container, _ = prepare(compose_cfg(*overrides))
    train(typed, tmp_path, container, max_iterations=2)
    resume = f"resume={tmp_path}"
    typed2, container2, run_dir = prepare(compose_cfg(*overrides, resume), [resume])
    rest = train(typed2, run_dir, container2)
    assert [r["iteration"] for r in rest.history] == [3, 4]
    assert all(r["episodes"] > 0 for r in rest.history)  # the window took new episodes
