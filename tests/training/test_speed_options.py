"""Speed options: the thread rule, torch.compile of the update, the GPU check script."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest
import torch

from quadrl.envs.factory import make_env
from quadrl.models import build_actor, build_critic
from quadrl.training import threads
from quadrl.training.factory import make_loss
from quadrl.training.run import prepare

ROOT = Path(__file__).resolve().parents[2]


@pytest.mark.parametrize(
    "cores, load, expected",
    [(2, 0.0, 2), (2, 1.0, 2), (2, 1.6, 1), (2, 5.0, 1), (16, 0.2, 4), (16, 13.5, 3), (1, 0, 1)],
)
def test_auto_threads_uses_only_idle_cores(monkeypatch, cores, load, expected):
    monkeypatch.setattr(threads.os, "sched_getaffinity", lambda _: set(range(cores)))
    monkeypatch.setattr(threads.os, "getloadavg", lambda: (load, load, load))
    assert threads.auto_threads() == expected
    assert threads.resolve_threads(0) == expected
    assert threads.resolve_threads(3) == 3 and threads.resolve_threads(None) is None


def test_auto_threads_falls_back_to_one_without_load_average(monkeypatch):
    def no_load():
        raise OSError

    monkeypatch.setattr(threads.os, "getloadavg", no_load)
    assert threads.auto_threads() == 1


def test_negative_threads_are_rejected(compose_cfg, tiny):
    from quadrl.config import ConfigError

    with pytest.raises((ConfigError, ValueError), match="torch_threads"):
        prepare(compose_cfg(*tiny, "torch_threads=-1"))


@pytest.mark.slow
@pytest.mark.parametrize("algo", ["ppo", "ppo_dwc"])
def test_compiled_update_gives_the_eager_loss_and_gradients(compose_cfg, tiny, algo):
    typed, _, _ = prepare(compose_cfg(*tiny, f"algo={algo}"))
    torch.manual_seed(0)
    env = make_env(typed.env, typed.sas, "cpu", seed=0)
    actor, critic = build_actor(env.action_spec), build_critic()
    from quadrl.models import collection_policy

    with torch.no_grad():
        batch = env.rollout(8, collection_policy(actor), break_when_any_done=False).reshape(-1)
    gen = torch.Generator().manual_seed(1)
    batch.set("advantage", torch.randn(batch.shape[0], 1, generator=gen))
    batch.set("value_target", torch.randn(batch.shape[0], 1, generator=gen))
    with torch.no_grad():  # move the policy off the behaviour policy: the clips bind
        for p in actor.parameters():
            p.add_(0.05 * torch.randn(p.shape, generator=gen))
    loss_module = make_loss(typed.algo, actor, critic)
    params = list(loss_module.parameters())
    results = []
    for fn in (loss_module, torch.compile(loss_module)):
        out = fn(batch.clone())
        total = sum(v for k, v in out.items() if k.startswith("loss_"))
        results.append((out, torch.autograd.grad(total, params)))
    (eager, g_eager), (compiled, g_compiled) = results
    assert 0.0 < float(eager["clip_fraction"]) < 1.0
    for k in eager.keys():  # noqa: SIM118 (iterating a TensorDict walks its batch dim)
        torch.testing.assert_close(compiled[k], eager[k], rtol=1e-4, atol=1e-5, msg=k)
    for a, b in zip(g_eager, g_compiled, strict=True):
        torch.testing.assert_close(b, a, rtol=1e-4, atol=1e-5)


@pytest.mark.slow
def test_training_with_compile_runs(compose_cfg, tiny, tmp_path):
    from quadrl.training.loop import train

    typed, container, _ = prepare(compose_cfg(*tiny, "algo=ppo", "compile=true"))
    result = train(typed, tmp_path, container, max_iterations=2)
    assert result.iterations == 2


@pytest.mark.slow
def test_gpu_check_script_runs_end_to_end_on_cpu(tmp_path):
    out = tmp_path / "bench.md"
    env = dict(os.environ, PYTHONPATH=str(ROOT), WANDB_MODE="disabled")
    proc = subprocess.run(
        [sys.executable, str(ROOT / "scripts" / "gpu_check.py"), "--device", "cpu", "--quick",
         "--write", str(out)],
        cwd=ROOT, env=env, capture_output=True, text=True, timeout=1200,
    )  # fmt: skip
    assert proc.returncode == 0, proc.stderr[-3000:]
    text = out.read_text()
    assert "<!-- gpu_check.py: begin -->" in text and "<!-- gpu_check.py: end -->" in text
    assert "gpu-marked tests" in text and "skipped" in text
    assert "| 256 |" in text  # the env benchmark ran at the small size
    for variant in ("ppo", "ppo_dwc_pd"):
        assert f"| {variant} | 0 |" in text


@pytest.mark.parametrize("n", [1, 2])
def test_each_iteration_logs_the_thread_count_it_ran_with(compose_cfg, tiny, tmp_path, n):
    from quadrl.training.loop import train

    overrides = [o for o in tiny if not o.startswith("torch_threads=")]
    typed, container, _ = prepare(compose_cfg(*overrides, "algo=ppo", f"torch_threads={n}"))
    try:
        result = train(typed, tmp_path, container, max_iterations=2)
    finally:
        torch.set_num_threads(1)  # the suite's setting (tests/conftest.py)
    assert [s["torch_threads"] for s in result.history] == [float(n), float(n)]
    csv = (tmp_path / "logs" / "train" / "scalars" / "torch_threads.csv").read_text().split()
    assert [float(row.split(",")[1]) for row in csv] == [float(n), float(n)]
