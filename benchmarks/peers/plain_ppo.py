"""A hand-written PPO in plain torch (CleanRL ``ppo_continuous_action.py`` style), used only
as a reference point by ``benchmarks/train.py``.

Same task (:class:`benchmarks.peers.vec_env.BatchedAttitudeEnv`, i.e. ``quadrl.dynamics.integrate``
with the quadrl env's reward, penalty and termination), same networks (2 x 64 tanh,
orthogonal init, last layer gain 0.01 / 1.0; Gaussian mean ``0.5 + 0.5 net(obs)`` in
throttle units, state-independent std ``0.5 exp(log_std)``) and the same hyperparameters
as the quadrl run it is compared with (read from its ``TrainConfig``): GAE that bootstraps
through truncations, per-minibatch advantage normalisation, clipped surrogate, squared-error
value loss times ``critic_coeff``, analytic entropy bonus, joint gradient clipping, Adam,
linear learning-rate decay over ``total_frames``. No TensorDict, no TorchRL.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable

import torch
from torch import Tensor, nn

from benchmarks.peers.vec_env import BatchedAttitudeEnv
from quadrl.config import TrainConfig
from quadrl.training.threads import apply_threads


def mlp(out_dim: int, out_gain: float, hidden: int = 64, obs_dim: int = 6) -> nn.Sequential:
    net = nn.Sequential(
        nn.Linear(obs_dim, hidden),
        nn.Tanh(),
        nn.Linear(hidden, hidden),
        nn.Tanh(),
        nn.Linear(hidden, out_dim),
    )
    layers = [m for m in net if isinstance(m, nn.Linear)]
    for i, layer in enumerate(layers):
        nn.init.orthogonal_(layer.weight, out_gain if i == len(layers) - 1 else math.sqrt(2.0))
        nn.init.zeros_(layer.bias)
    return net


class Agent(nn.Module):
    def __init__(self, hidden: int, init_std: float) -> None:
        super().__init__()
        self.actor = mlp(4, 0.01, hidden)
        self.critic = mlp(1, 1.0, hidden)
        self.log_std = nn.Parameter(torch.full((4,), math.log(init_std)))

    def value(self, obs: Tensor) -> Tensor:
        return self.critic(obs).squeeze(-1)

    def mean(self, obs: Tensor) -> Tensor:
        """Deterministic throttle (the Gaussian mean), ``(*B, 4)``."""
        return 0.5 + 0.5 * self.actor(obs)

    def dist(self, obs: Tensor) -> torch.distributions.Normal:
        return torch.distributions.Normal(self.mean(obs), 0.5 * self.log_std.exp())


def train(
    cfg: TrainConfig,
    callback: Callable[[dict[str, float], Agent], bool] | None = None,
) -> dict[str, float]:
    """Train on ``cfg``'s task and hyperparameters; ``callback(stats, agent)`` after every
    iteration, True stops. Returns the last iteration's stats."""
    if cfg.sas.enabled or cfg.algo.loss != "clip":
        raise ValueError("the plain-torch peer implements only plain PPO without SAS")
    torch.manual_seed(cfg.seed)
    apply_threads(cfg.torch_threads)
    a, n_envs = cfg.algo, cfg.env.num_envs
    n_steps = cfg.collector.frames_per_batch // n_envs  # rollout length per env
    batch = n_envs * n_steps
    minibatch = batch // a.num_minibatches
    n_iters = max(1, math.ceil(cfg.collector.total_frames / batch))

    env = BatchedAttitudeEnv(cfg.env, seed=cfg.seed)
    agent = Agent(cfg.model.hidden, cfg.model.init_std)
    optim = torch.optim.Adam(agent.parameters(), lr=cfg.optim.lr, eps=cfg.optim.eps)
    # optim.max_grad_norm: null = no clipping (regime=disc), as in quadrl's loop
    max_norm = math.inf if cfg.optim.max_grad_norm is None else cfg.optim.max_grad_norm

    obs_buf = torch.zeros(n_steps, n_envs, 6)
    final_obs_buf = torch.zeros(n_steps, n_envs, 6)
    act_buf = torch.zeros(n_steps, n_envs, 4)
    logp_buf = torch.zeros(n_steps, n_envs)
    rew_buf = torch.zeros(n_steps, n_envs)
    term_buf = torch.zeros(n_steps, n_envs)
    done_buf = torch.zeros(n_steps, n_envs)

    obs = env.reset()
    ep_return = torch.zeros(n_envs)
    start, frames, stats = time.perf_counter(), 0, {}
    for iteration in range(1, n_iters + 1):
        if cfg.optim.anneal_lr:
            optim.param_groups[0]["lr"] = cfg.optim.lr * (1.0 - (iteration - 1) / n_iters)

        # ---- collect n_steps x n_envs transitions
        t_collect = time.perf_counter()
        finished = []
        with torch.no_grad():
            for t in range(n_steps):
                dist = agent.dist(obs)
                action = dist.sample()
                obs_buf[t], act_buf[t] = obs, action
                logp_buf[t] = dist.log_prob(action).sum(-1)
                obs, reward, term, trunc, final_obs = env.step(action)
                rew_buf[t], final_obs_buf[t] = reward, final_obs
                term_buf[t], done_buf[t] = term.float(), (term | trunc).float()
                ep_return += reward
                done = term | trunc
                if bool(done.any()):
                    finished.append(ep_return[done].clone())
                    ep_return = torch.where(done, 0.0, ep_return)

            # ---- GAE: bootstrap from the pre-reset next state unless it terminated
            values = agent.value(obs_buf)
            next_values = agent.value(final_obs_buf)
            delta = rew_buf + a.gamma * next_values * (1.0 - term_buf) - values
            adv = torch.zeros_like(rew_buf)
            last = torch.zeros(n_envs)
            for t in reversed(range(n_steps)):
                last = delta[t] + a.gamma * a.lmbda * (1.0 - done_buf[t]) * last
                adv[t] = last
            returns = adv + values
        collect_time = time.perf_counter() - t_collect

        # ---- num_epochs passes of num_minibatches minibatches
        t_update = time.perf_counter()
        b_obs, b_act = obs_buf.reshape(batch, 6), act_buf.reshape(batch, 4)
        b_logp, b_adv, b_ret = logp_buf.reshape(-1), adv.reshape(-1), returns.reshape(-1)
        for _ in range(a.num_epochs):
            perm = torch.randperm(batch)
            for k in range(a.num_minibatches):
                idx = perm[k * minibatch : (k + 1) * minibatch]
                dist = agent.dist(b_obs[idx])
                ratio = (dist.log_prob(b_act[idx]).sum(-1) - b_logp[idx]).exp()
                mb_adv = b_adv[idx]
                if a.normalize_advantage:
                    mb_adv = (mb_adv - mb_adv.mean()) / (mb_adv.std() + 1e-8)
                pg_loss = -torch.min(
                    ratio * mb_adv, ratio.clamp(1 - a.clip_epsilon, 1 + a.clip_epsilon) * mb_adv
                ).mean()
                v_loss = (agent.value(b_obs[idx]) - b_ret[idx]).square().mean()
                entropy = dist.entropy().sum(-1).mean()
                loss = pg_loss + a.critic_coeff * v_loss - a.entropy_coeff * entropy
                optim.zero_grad(set_to_none=True)
                loss.backward()
                nn.utils.clip_grad_norm_(agent.parameters(), max_norm)
                optim.step()
        frames += batch
        stats = {
            "iteration": iteration,
            "frames": frames,
            "fps": frames / (time.perf_counter() - start),
            "collect_time_s": collect_time,
            "update_time_s": time.perf_counter() - t_update,
            "loss_objective": float(pg_loss),
            "loss_critic": float(v_loss),
        }
        if finished:
            stats["return_mean"] = float(torch.cat(finished).mean())
        if callback is not None and callback(stats, agent):
            break
    return stats
