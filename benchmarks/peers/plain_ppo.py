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


class PlainPPO:
    """The peer's training state and the three phases of one iteration, on plain tensors:
    :meth:`collect` (``n_steps`` x ``n_envs`` transitions), :meth:`advantages` (GAE) and
    :meth:`update` (``num_epochs`` x ``num_minibatches`` gradient steps). :func:`train`
    runs them in a loop; ``benchmarks/paired.py`` times them against quadrl's."""

    def __init__(self, cfg: TrainConfig) -> None:
        if cfg.sas.enabled or cfg.algo.loss != "clip":
            raise ValueError("the plain-torch peer implements only plain PPO without SAS")
        torch.manual_seed(cfg.seed)
        apply_threads(cfg.torch_threads)
        self.cfg = cfg
        self.n_envs = n_envs = cfg.env.num_envs
        self.n_steps = n_steps = cfg.collector.frames_per_batch // n_envs  # per env
        self.batch = n_envs * n_steps
        self.minibatch = self.batch // cfg.algo.num_minibatches
        self.n_iters = max(1, math.ceil(cfg.collector.total_frames / self.batch))

        self.env = BatchedAttitudeEnv(cfg.env, seed=cfg.seed)
        self.agent = Agent(cfg.model.hidden, cfg.model.init_std)
        self.optim = torch.optim.Adam(self.agent.parameters(), lr=cfg.optim.lr, eps=cfg.optim.eps)
        # optim.max_grad_norm: null = no clipping (regime=disc), as in quadrl's loop
        mg = cfg.optim.max_grad_norm
        self.max_norm = math.inf if mg is None else mg

        self.obs_buf = torch.zeros(n_steps, n_envs, 6)
        self.final_obs_buf = torch.zeros(n_steps, n_envs, 6)
        self.act_buf = torch.zeros(n_steps, n_envs, 4)
        self.logp_buf = torch.zeros(n_steps, n_envs)
        self.rew_buf = torch.zeros(n_steps, n_envs)
        self.term_buf = torch.zeros(n_steps, n_envs)
        self.done_buf = torch.zeros(n_steps, n_envs)
        self.adv = torch.zeros(n_steps, n_envs)
        self.returns = torch.zeros(n_steps, n_envs)

        self.obs = self.env.reset()
        self.ep_return = torch.zeros(n_envs)

    @torch.no_grad()
    def collect(self) -> list[Tensor]:
        """``n_steps`` steps of every env into the buffers; the returns of the episodes
        that ended."""
        agent, env = self.agent, self.env
        finished = []
        for t in range(self.n_steps):
            dist = agent.dist(self.obs)
            action = dist.sample()
            self.obs_buf[t], self.act_buf[t] = self.obs, action
            self.logp_buf[t] = dist.log_prob(action).sum(-1)
            self.obs, reward, term, trunc, final_obs = env.step(action)
            self.rew_buf[t], self.final_obs_buf[t] = reward, final_obs
            self.term_buf[t], self.done_buf[t] = term.float(), (term | trunc).float()
            self.ep_return += reward
            done = term | trunc
            if bool(done.any()):
                finished.append(self.ep_return[done].clone())
                self.ep_return = torch.where(done, 0.0, self.ep_return)
        return finished

    @torch.no_grad()
    def advantages(self) -> None:
        """GAE: bootstrap from the pre-reset next state unless it terminated."""
        a, agent = self.cfg.algo, self.agent
        values = agent.value(self.obs_buf)
        next_values = agent.value(self.final_obs_buf)
        delta = self.rew_buf + a.gamma * next_values * (1.0 - self.term_buf) - values
        adv = torch.zeros_like(self.rew_buf)
        last = torch.zeros(self.n_envs)
        for t in reversed(range(self.n_steps)):
            last = delta[t] + a.gamma * a.lmbda * (1.0 - self.done_buf[t]) * last
            adv[t] = last
        self.adv, self.returns = adv, adv + values

    def update(self) -> tuple[Tensor, Tensor]:
        """``num_epochs`` passes of ``num_minibatches`` minibatches; the last minibatch's
        policy and value losses."""
        a, agent, optim = self.cfg.algo, self.agent, self.optim
        batch, minibatch = self.batch, self.minibatch
        b_obs, b_act = self.obs_buf.reshape(batch, 6), self.act_buf.reshape(batch, 4)
        b_logp, b_adv = self.logp_buf.reshape(-1), self.adv.reshape(-1)
        b_ret = self.returns.reshape(-1)
        pg_loss = v_loss = torch.zeros(())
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
                nn.utils.clip_grad_norm_(agent.parameters(), self.max_norm)
                optim.step()
        return pg_loss, v_loss


def train(
    cfg: TrainConfig,
    callback: Callable[[dict[str, float], Agent], bool] | None = None,
) -> dict[str, float]:
    """Train on ``cfg``'s task and hyperparameters; ``callback(stats, agent)`` after every
    iteration, True stops. Returns the last iteration's stats."""
    ppo = PlainPPO(cfg)
    start, frames, stats = time.perf_counter(), 0, {}
    for iteration in range(1, ppo.n_iters + 1):
        if cfg.optim.anneal_lr:
            lr = cfg.optim.lr * (1.0 - (iteration - 1) / ppo.n_iters)
            ppo.optim.param_groups[0]["lr"] = lr
        t_collect = time.perf_counter()
        finished = ppo.collect()
        ppo.advantages()
        collect_time = time.perf_counter() - t_collect
        t_update = time.perf_counter()
        pg_loss, v_loss = ppo.update()
        frames += ppo.batch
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
        if callback is not None and callback(stats, ppo.agent):
            break
    return stats
