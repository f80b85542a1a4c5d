"""Mutation testing of quadrl's core: does each small, realistic bug fail a test?

A curated list of mutants (:data:`MUTANTS`), each one textual edit of one core module (a
swapped sign, a wrong key, a dropped call, an off-by-one: the bugs a reviewer fears, not
random operator flips), is applied one at a time to a scratch copy of the repository; the
tests relevant to that module run against the copy with ``-x`` and a timeout. A mutant is

- ``killed``: a test failed (or the run hit the timeout: ``timeout``),
- ``survived``: every test passed, so no test notices this bug,
- ``stale``: its original text is no longer in the module (the code moved on: update it).

Why not mutmut: its generic operators (``+`` -> ``-`` on every line, string literals,
keyword defaults) make thousands of mutants of these modules, most of them equivalent or
absurd; under this machine's 2-core budget it does not finish, and its survivors would be
noise. Here every mutant says what bug it models, so a survivor is a finding.

Usage (from the repository root; ``docs/testing.md`` has the latest results)::

    nice -n 5 python tools/mutate.py --jobs 2        # all mutants
    python tools/mutate.py --list                    # ids, modules, tests
    python tools/mutate.py --only loop-gae-swap env-reward-sign
    python tools/mutate.py --module quadrl/envs --markdown results.md
"""

from __future__ import annotations

import argparse
import os
import queue
import shutil
import subprocess
import sys
import tempfile
import time
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
COPY = ("quadrl", "tests", "conf", "scripts", "benchmarks", "pyproject.toml")


@dataclass(frozen=True)
class Mutant:
    """One bug: replace ``old`` (must occur exactly once in ``path``) by ``new``."""

    id: str
    path: str
    old: str
    new: str
    tests: tuple[str, ...]
    why: str


# The tests each mutant runs, most targeted first (-x stops at the first failure). Tests
# that shell out to a whole study or script (test_reproduce_quick, test_eval_script) are
# left out: minutes each on 2 cores, and what they check is covered by in-process tests.
PROPS = "tests/properties"
DYN = ("tests/dynamics", PROPS)
ENV = ("tests/envs", PROPS, "tests/training/test_wiring.py")
SAS = (
    "tests/transforms",
    "tests/controllers/test_pd.py",
    PROPS,
    "tests/evaluation/test_eval_known_controllers.py",
)
CTRL = ("tests/controllers", PROPS, "tests/transforms")
OBJ = ("tests/objectives", "tests/training/test_wiring.py")
# the learning tests (test_train.py, minutes each on a loaded machine) are the last net;
# every loop mutant below has a deterministic test in these two files
LOOP = ("tests/training/test_wiring.py", "tests/training/test_resume.py")
EVAL = (
    "tests/evaluation/test_eval_known_controllers.py",
    "tests/evaluation/test_eval_rollout.py",
    "tests/evaluation/test_eval_scenarios.py",
)
METRICS = (
    "tests/evaluation/test_metric_edges.py",
    "tests/evaluation/test_eval_metrics.py",
    "tests/evaluation/test_eval_rollout.py",
)
REPRO = (
    "tests/reproduce/test_verdict_edges.py",
    "tests/reproduce/test_stats.py",
    "tests/reproduce/test_claims_report.py",
)
PLOT = ("tests/plotting/test_plotting.py", "tests/plotting/test_plotted_data.py")

M = "quadrl/dynamics/model.py"
E = "quadrl/envs/attitude.py"
PEN = "quadrl/envs/penalty.py"
T = "quadrl/transforms/sas.py"
LAWS = "quadrl/controllers/laws.py"
PID = "quadrl/controllers/pid.py"
D = "quadrl/objectives/dwc.py"
LOSS = "quadrl/objectives/loss.py"
L = "quadrl/training/loop.py"
S = "quadrl/training/state.py"
CTL = "quadrl/evaluation/controllers.py"
API = "quadrl/evaluation/api.py"
RO = "quadrl/evaluation/rollout.py"
MET = "quadrl/results/metrics.py"
STATS = "quadrl/results/stats.py"
ST = "quadrl/apps/reproduce/stats.py"
CL = "quadrl/apps/reproduce/claims.py"
BARS = "quadrl/plotting/bars.py"
RESP = "quadrl/plotting/responses.py"

MUTANTS: tuple[Mutant, ...] = (
    # ---------------------------------------------------------------- dynamics (Eqs. 1-4)
    Mutant(
        "dyn-roll-gain-iy",
        M,
        '"roll_gain": p.arm_length * p.thrust_coeff * w2 / ix',
        '"roll_gain": p.arm_length * p.thrust_coeff * w2 / iy',
        DYN,
        "roll gain divided by the pitch inertia (equal in Table 2)",
    ),
    Mutant(
        "dyn-gyro-sign",
        M,
        "+ c.gyro_y * p * s_d",
        "- c.gyro_y * p * s_d",
        DYN,
        "gyroscopic term of the pitch axis with the wrong sign",
    ),
    Mutant(
        "dyn-rotor-order",
        M,
        "s_d = s1 - s2 + s3 - s4",
        "s_d = s1 + s2 - s3 - s4",
        DYN,
        "rotor-speed difference with the wrong rotor pairing",
    ),
    Mutant(
        "dyn-cross-y",
        M,
        '"cross_y": (iz - ix) / iy',
        '"cross_y": (ix - iz) / iy',
        DYN,
        "inertia cross-coupling of pitch with the wrong sign",
    ),
    Mutant(
        "dyn-euler-new-rates",
        M,
        "attitude = attitude + h * rates\n",
        "attitude = attitude + h * (rates + h * acc)\n",
        DYN,
        "Euler step integrates the attitude with the updated rates",
    ),
    Mutant(
        "dyn-no-clamp",
        M,
        "        rates = rates.clamp(-rate_limit, rate_limit)\n",
        "        rates = rates\n",
        DYN,
        "rate limit not applied after a step",
    ),
    Mutant(
        "dyn-substep-h",
        M,
        "h = dt / substeps",
        "h = dt",
        DYN,
        "each sub-step advances a whole control step",
    ),
    Mutant(
        "dyn-rk4-weight",
        M,
        "(k1a + 2.0 * r2 + 2.0 * r3 + r4)",
        "(k1a + 2.0 * r2 + r3 + r4)",
        DYN,
        "RK4 attitude stage weight wrong",
    ),
    # ---------------------------------------------------------------- env (Eq. 18, episodes)
    Mutant(
        "env-reward-sign",
        E,
        ".mul_(-beta)",
        ".mul_(beta)",
        ENV,
        "rate penalty rewarded instead of penalised",
    ),
    Mutant(
        "env-term-no-yaw",
        E,
        "terminated = attitude.abs().amax(-1, keepdim=True)",
        "terminated = attitude[..., :2].abs().amax(-1, keepdim=True)",
        ENV,
        "yaw leaving the envelope does not terminate",
    ),
    Mutant(
        "env-trunc-off-by-one",
        E,
        "truncated = step_count >= max_steps",
        "truncated = step_count > max_steps",
        ENV,
        "episodes one step too long",
    ),
    Mutant(
        "env-obs-attitude",
        E,
        "obs = torch.cat((error, rates), dim=-1).mul_(obs_scale)",
        "obs = torch.cat((attitude, rates), dim=-1).mul_(obs_scale)",
        ENV,
        "the step's observation holds the attitude, not the error (reset's is right)",
    ),
    Mutant(
        "env-partial-reset-redraw",
        E,
        "self._param_tensors[name] = value if mask is None else torch.where(mask, value, cur)",
        "self._param_tensors[name] = value",
        ENV,
        "a partial reset redraws the airframe of envs still running",
    ),
    Mutant(
        "env-stale-coefficients",
        E,
        "        self._refresh_coefficients()\n\n    def _sense(",
        "\n    def _sense(",
        ENV,
        "randomised parameters drawn but the dynamics keep the old coefficients",
    ),
    Mutant(
        "env-penalty-off-by-one",
        PEN,
        "(max_steps - step_count + 1).to(dtype)",
        "(max_steps - step_count).to(dtype)",
        ENV,
        "termination penalty one step short (crashing at the last step is free)",
    ),
    Mutant(
        "env-no-saturation",
        E,
        "command = action if saturated else action.clamp(0.0, 1.0)  # actuator saturation",
        "command = action  # actuator saturation",
        ENV,
        "throttles outside [0, 1] applied as they are",
    ),
    # ---------------------------------------------------------------- SAS (Eqs. 14-15)
    Mutant(
        "sas-residual-sign",
        LAWS,
        ".add_(residual).clamp_(0.0, 1.0)",
        ".sub_(residual).clamp_(0.0, 1.0)",
        SAS,
        "residual subtracted (Eq. 14, transform and fused step alike)",
    ),
    Mutant(
        "sas-error-sign",
        T,
        "        error = attitude - self._target(tensordict)\n        applied",
        "        error = self._target(tensordict) - attitude\n        applied",
        SAS,
        "SAS transform's error as desired minus attitude (positive feedback)",
    ),
    Mutant(
        "env-reset-merge-swap",
        E,
        "else torch.where(kept, value, new)",
        "else torch.where(kept, new, value)",
        ENV,
        "partial reset: running envs take the fresh state, reset envs keep the old one",
    ),
    Mutant(
        "env-reset-no-pad",
        E,
        "value.masked_fill(reset_rows, 0) if new is None",
        "value if new is None",
        ENV,
        "partial reset: stale entries (the action) kept in the reset rows, not zeroed",
    ),
    Mutant(
        "env-step-mdp-keeps-reward",
        E,
        "root = {k: v for k, v in entries.items() if k not in excluded}",
        'root = {k: v for k, v in entries.items() if k != "next"}',
        ENV,
        "the env's own step_and_maybe_reset carries the done flags and reward into the root",
    ),
    Mutant(
        "env-step-mdp-stale-obs",
        E,
        "        for key in from_next:\n",
        "        for key in from_next[1:]:\n",
        ENV,
        "the env's own step_and_maybe_reset leaves the first next entry (the observation) stale",
    ),
    Mutant(
        "env-return-no-reward",
        E,
        "reward + 0.0 if prev is None else prev + reward",
        "reward + 0.0 if prev is None else prev",
        ENV,
        "the fused reward sum never adds the step's reward",
    ),
    Mutant(
        "sas-fused-error-sign",
        E,
        "error = attitude - self.target(tensordict)",
        "error = self.target(tensordict) - attitude",
        SAS + ENV,
        "the env's fused SAS step with the error's sign flipped",
    ),
    Mutant(
        "sas-fused-nominal-lift",
        E,
        "lift = self.total_lift if self._sas_lift is None else self._sas_lift",
        "lift = 2.0 if self._sas_lift is None else self._sas_lift",
        SAS + ENV,
        "the fused SAS step uses the nominal lift, not the env's (per-env) airframe",
    ),
    Mutant(
        "sas-spec-one-sided",
        T,
        "Bounded(\n            -lim, lim,",
        "Bounded(\n            0.0, lim,",
        SAS,
        "residual action spec one-sided",
    ),
    Mutant(
        "sas-no-clip",
        LAWS,
        ".add_(residual).clamp_(0.0, 1.0)",
        ".add_(residual)",
        SAS,
        "applied throttle not clipped by the SAS (Eq. 14's clip)",
    ),
    # ---------------------------------------------------------------- PD law, mixer, PID
    Mutant(
        "mix-a2-sign",
        LAWS,
        "a2 = lift - t_psi - 2.0 * t_phi",
        "a2 = lift - t_psi + 2.0 * t_phi",
        CTRL,
        "mixer: rotor 2 with the wrong roll sign",
    ),
    Mutant(
        "mix-scale",
        LAWS,
        "return 0.25 * torch.stack(",
        "return 0.5 * torch.stack(",
        CTRL,
        "mixer scale",
    ),
    Mutant(
        "mix-per-env-lift",
        LAWS,
        "lift = lift.reshape(lift.shape[0], *([1] * (tau.ndim - 2)))",
        "lift = lift.reshape(*([1] * (tau.ndim - 2)), lift.shape[0])",
        CTRL,
        "per-env lift broadcast along time instead of envs in a rollout",
    ),
    Mutant(
        "pd-kd-sign",
        LAWS,
        "return k_p * error + k_d * rates",
        "return k_p * error - k_d * rates",
        CTRL,
        "PD damping with the wrong sign",
    ),
    Mutant(
        "pid-error-sign",
        PID,
        "error = attitude - tensordict.get(keys.DESIRED_ATTITUDE)",
        "error = tensordict.get(keys.DESIRED_ATTITUDE) - attitude",
        CTRL,
        "PID error sign",
    ),
    # ---------------------------------------------------------------- DWC objective (Eqs. 10-13)
    Mutant(
        "dwc-clip-side",
        D,
        "clipped = torch.where(optimistic, log_ratio_dims > hi, log_ratio_dims < lo)",
        "clipped = torch.where(optimistic, log_ratio_dims < lo, log_ratio_dims > hi)",
        OBJ,
        "clip on the wrong side of the band for the advantage's sign",
    ),
    Mutant(
        "dwc-product-mean",
        D,
        "weight = log_f.sum(-1, keepdim=True).exp()",
        "weight = log_f.mean(-1, keepdim=True).exp()",
        OBJ,
        "product of ratios replaced by their geometric mean",
    ),
    Mutant(
        "dwc-no-self-normalize",
        D,
        "        objective = objective / masked_mean(weight.detach().squeeze(-1), mask)\n",
        "        objective = objective\n",
        OBJ,
        "self-normalisation dropped",
    ),
    Mutant(
        "dwc-jis-per-dim",
        D,
        "0.5 * log_ratio_dims.sum(-1).square()",
        "0.5 * log_ratio_dims.square().sum(-1)",
        OBJ,
        "J_IS from per-dimension instead of joint log-ratios",
    ),
    Mutant(
        "eq12-factor",
        D,
        "        alpha_is *= 2.0\n",
        "        alpha_is *= is_factor\n",
        OBJ,
        "Eq. 12 multiplies by k instead of 2",
    ),
    Mutant(
        "eq12-band",
        D,
        "elif mean_j_is < is_target / is_factor:",
        "elif mean_j_is < is_target:",
        OBJ,
        "Eq. 12's lower band edge wrong",
    ),
    Mutant(
        "loss-is-no-alpha",
        LOSS,
        'out.set("loss_is", self.alpha_is * j_is)',
        'out.set("loss_is", j_is)',
        OBJ,
        "IS loss not weighted by alpha_IS",
    ),
    Mutant(
        "loss-is-all-samples",
        LOSS,
        "is_mask = on_policy if mask is None else mask & on_policy",
        "is_mask = mask",
        OBJ,
        "J_IS over reused off-policy samples too",
    ),
    Mutant(
        "lean-critic-coeff",
        "quadrl/objectives/lean.py",
        "loss_value = self.critic_coeff * loss_value",
        "loss_value = loss_value",
        OBJ,
        "lean critic loss not weighted by critic_coeff",
    ),
    Mutant(
        "lean-critic-target",
        "quadrl/objectives/lean.py",
        "target_return = tensordict.get(self.tensor_keys.value_target, None)",
        "target_return = tensordict.get(self.tensor_keys.value, None)",
        OBJ,
        "lean critic regresses on the stored value instead of the value target",
    ),
    # ---------------------------------------------------------------- training loop's update
    Mutant(
        "loop-gae-swap",
        "quadrl/training/factory.py",
        "gamma=cfg.algo.gamma,\n        lmbda=cfg.algo.lmbda,",
        "gamma=cfg.algo.lmbda,\n        lmbda=cfg.algo.gamma,",
        LOOP,
        "issue 15's example: GAE with gamma and lambda swapped",
    ),
    Mutant(
        "loop-alpha-key",
        L,
        'math.isfinite(stats.get("J_IS", math.nan))',
        'math.isfinite(stats.get("J_is", math.nan))',
        LOOP,
        "issue 15's example: alpha_IS never updated (key typo)",
    ),
    Mutant(
        "loop-gae-flat",
        L,
        "            gae_in_one_pass(learner.advantage, batch)\n"
        "        return batch.reshape(-1), {}",
        "            data = batch.reshape(-1)\n"
        "            gae_in_one_pass(learner.advantage, data)\n"
        "        return data, {}",
        LOOP,
        "GAE over the flattened batch: episodes of different envs run into each other",
    ),
    Mutant(
        "loop-lr-anneal",
        "quadrl/training/schedule.py",
        "(1.0 - (iteration - self.anchor_iter) / span)",
        "(1.0 - (iteration + 1 - self.anchor_iter) / span)",
        LOOP,
        "learning-rate schedule one iteration ahead (last iteration at lr 0)",
    ),
    Mutant(
        "loop-no-grad-clip",
        L,
        "params, max_norm if max_norm is not None else math.inf",
        "params, math.inf",
        LOOP,
        "optim.max_grad_norm ignored",
    ),
    Mutant(
        "loop-drop-aux-losses",
        L,
        'if k.startswith("loss_")',
        'if k in ("loss_objective", "loss_critic")',
        LOOP,
        "entropy and IS losses left out of the optimised sum",
    ),
    Mutant(
        "loop-window-oldest",
        "quadrl/training/episodes.py",
        'torch.cat((self.returns, pick("episode_reward")))[-self.size :]',
        'torch.cat((self.returns, pick("episode_reward")))[: self.size]',
        LOOP,
        "episode window keeps the oldest returns",
    ),
    Mutant(
        "loop-resume-no-window",
        S,
        "        episodes.load_state_dict(self.episodes)\n",
        "",
        LOOP,
        "resume forgets the episode window",
    ),
    Mutant(
        "loop-resume-no-env-rng",
        E,
        "        self._generator.set_state(generator)\n",
        "",
        ("tests/envs/test_env_state.py", *LOOP),
        "resume does not restore the env's generator",
    ),
    Mutant(
        "loop-resume-no-torch-rng",
        S,
        "        torch.set_rng_state(self.torch_rng.cpu())\n",
        "",
        LOOP,
        "resume does not restore torch's RNG (policy sampling)",
    ),
    Mutant(
        "loop-resume-no-carrier",
        S,
        "        load_collector_carrier(collector, self.carrier)\n",
        "",
        LOOP,
        "resume restarts every env from a reset instead of mid-episode",
    ),
    Mutant(
        "loop-resume-no-reuse",
        S,
        "            reuse.load_state_dict(self.reuse)\n",
        "            pass\n",
        LOOP,
        "resume forgets DISC's kept batches (batch reuse)",
    ),
    Mutant(
        "env-state-no-params",
        E,
        "            self._param_tensors[name] = value.to(self.device, torch.float64).clone()\n",
        "            pass\n",
        ("tests/envs/test_env_state.py", *LOOP),
        "a loaded env state keeps the env's own per-env airframes and models",
    ),
    Mutant(
        "loop-resume-no-truncate",
        L,
        "        truncate_csv(run_dir, frames)  # rows a killed run logged after its checkpoint\n",
        "",
        LOOP,
        "a killed run's rows logged after its checkpoint stay in the CSVs",
    ),
    # ---------------------------------------------------------------- evaluation
    Mutant(
        "eval-policy-no-sas",
        CTL,
        "            self.loaded.config.sas,\n",
        "            SasConfig(),\n",
        EVAL,
        "issue 15's example: a SAS-trained policy evaluated without its SAS",
    ),
    Mutant(
        "eval-policy-nominal-airframe",
        CTL,
        "        return make_env(\n            env_cfg,",
        '        kwargs.pop("params_overrides", None)\n'
        "        return make_env(\n            env_cfg,",
        EVAL,
        "issue 15's example: policy evaluated on the nominal airframe",
    ),
    Mutant(
        "eval-end-default-airframe",
        API,
        "res = evaluate(ctrl, scenario, loaded.config.env, device, MetricOptions())",
        "res = evaluate(ctrl, scenario, None, device, MetricOptions())",
        EVAL,
        "end-of-training evaluation on the default airframe, not the training one",
    ),
    Mutant(
        "eval-alive-reenter",
        RO,
        'alive.append(alive[-1] & ~nxt.get("terminated")',
        'alive.append(~nxt.get("terminated")',
        EVAL,
        "a run that re-enters the envelope counts as alive again",
    ),
    Mutant(
        "eval-hover-throttle",
        RO,
        "hover_throttle=(base.total_lift.double().cpu().numpy() / 4.0)",
        "hover_throttle=(base.total_lift.double().cpu().numpy() / 2.0)",
        EVAL,
        "hover throttle (control effort's reference) wrong",
    ),
    Mutant(
        "met-mae-abs-of-mean",
        MET,
        "return np.abs(e[:, in_window]).mean(axis=1)",
        "return np.abs(e[:, in_window].mean(axis=1))",
        METRICS,
        "steady-state MAE as |mean error|: a zero-mean oscillation scores 0",
    ),
    Mutant(
        "met-iae-rectangle",
        MET,
        "return dt * (a.sum(axis=1) - 0.5 * (a[:, 0] + a[:, -1]))",
        "return dt * a.sum(axis=1)",
        METRICS,
        "IAE by rectangles instead of trapezoids",
    ),
    Mutant(
        "met-settle-nan-inside",
        MET,
        "outside = ~(mag <= band_deg)",
        "outside = mag > band_deg",
        METRICS,
        "masked (NaN) samples count as settled",
    ),
    Mutant(
        "met-overshoot-base",
        MET,
        "np.maximum(peak - 1.0, 0.0)",
        "np.maximum(peak, 0.0)",
        METRICS,
        "overshoot measured from 0 instead of from the target",
    ),
    Mutant(
        "met-std-ddof",
        STATS,
        "np.sqrt((dev**2).sum(axis=0) / (n - 1))",
        "np.sqrt((dev**2).sum(axis=0) / n)",
        METRICS,
        "population instead of sample std",
    ),
    Mutant(
        "met-rise-from-zero",
        MET,
        "rise = times[1] - times[0]",
        "rise = times[1]",
        METRICS,
        "rise time measured from t = 0",
    ),
    # ---------------------------------------------------------------- reproduction verdicts
    Mutant(
        "rule-combine-any",
        ST,
        "if vs and all(v == HOLDS for v in vs):",
        "if vs and any(v == HOLDS for v in vs):",
        REPRO,
        "a claim holds when any part holds",
    ),
    Mutant(
        "rule-secondary-counted",
        CL,
        "stats.combine(f.verdict for f in self.findings if f.primary)",
        "stats.combine(f.verdict for f in self.findings)",
        REPRO,
        "secondary findings count for the claim's verdict",
    ),
    Mutant(
        "rule-mean-not-ci",
        ST,
        "    if ci.low > 0:\n",
        "    if ci.mean > 0:\n",
        REPRO,
        "holds when the mean difference is positive, whatever the interval",
    ),
    Mutant(
        "rule-orientation",
        ST,
        "sign = 1.0 if higher_is_better else -1.0",
        "sign = 1.0",
        REPRO,
        "lower-is-better measures not reoriented",
    ),
    Mutant(
        "rule-censor-side",
        ST,
        "if v == HOLDS and cens_a:",
        "if v == HOLDS and cens_b:",
        REPRO,
        "censoring guard on the wrong side",
    ),
    Mutant(
        "rule-sustained-first",
        ST,
        "s[below[-1] + 1]",
        "s[below[0] + 1]",
        REPRO,
        "convergence at the first crossing instead of the sustained one",
    ),
    Mutant(
        "rule-t-df",
        STATS,
        "student_t_quantile(0.5 + level / 2, k - 1)",
        "student_t_quantile(0.5 + level / 2, k)",
        REPRO + METRICS,
        "t interval with n degrees of freedom",
    ),
    # ---------------------------------------------------------------- figures from their data
    Mutant(
        "plot-bars-median",
        BARS,
        'mean = float(fin.mean()) if fin.size else float("nan")',
        'mean = float(np.median(fin)) if fin.size else float("nan")',
        PLOT,
        "bars show the median, not the mean",
    ),
    Mutant(
        "plot-response-axis",
        RESP,
        "return np.where(t.alive[run], t.attitude_deg[run, :, axis], np.nan)",
        "return np.where(t.alive[run], t.attitude_deg[run, :, (axis + 1) % 3], np.nan)",
        PLOT,
        "each panel plots the next axis's angle",
    ),
    Mutant(
        "plot-arm-sum",
        BARS,
        'total = run_metric(s, "iae_deg_s").sum(axis=1)',
        'total = run_metric(s, "iae_deg_s").mean(axis=1)',
        PLOT,
        "error vs arm length: mean over axes instead of the sum",
    ),
    Mutant(
        "loop-threads-log-stale",
        L,
        "torch_threads=float(torch.get_num_threads()),",
        "torch_threads=1.0,",
        ("tests/training/test_speed_options.py",),
        "the logged thread count is a constant, not the count the iteration ran with",
    ),
    Mutant(
        "values-no-padding",
        "quadrl/objectives/values.py",
        "pad = (-(n_real + _PAD_MIN)) % _PAD_BLOCK + _PAD_MIN",
        "pad = 0",
        ("tests/training/test_batch_values.py",),
        "real rows in the matrix product's tail block: values off by an ulp from two passes",
    ),
    Mutant(
        "values-reset-rows-shared",
        "quadrl/objectives/values.py",
        "    own_row = done.clone()  # next rows the root rows do not hold",
        "    own_row = torch.zeros_like(done)  # next rows the root rows do not hold",
        ("tests/training/test_batch_values.py",),
        "V(next_obs) at a reset taken from the fresh start's root row",
    ),
    Mutant(
        "values-always-two-passes",
        "quadrl/objectives/values.py",
        "    if not _next_is_following_root(roots, nexts, done):",
        "    if True:",
        ("tests/training/test_batch_values.py",),
        "the one-pass path never taken (slow, same numbers)",
    ),
    Mutant(
        "train-refusal-late",
        "scripts/train.py",
        "    if not multirun and not resumed:  # a bad value: refused before the imports below",
        "    if False:  # a bad value: refused before the imports below",
        ("tests/training/test_config.py",),
        "a bad value of a single run is checked only after TorchRL is imported",
    ),
    Mutant(
        "bool-override-coerced",
        "quadrl/config.py",
        "        if isinstance(value, bool) or (value is None and node._is_optional()):",
        "        if not isinstance(value, str) or (value is None and node._is_optional()):",
        ("tests/training/test_config.py",),
        "an int given to a bool key (compile=2) passes, and OmegaConf reads it as true",
    ),
    Mutant(
        "bool-override-unchecked-in-plan",
        "quadrl/training/run.py",
        "    check_override_types(overrides, TrainConfig)\n",
        "",
        ("tests/training/test_config.py",),
        "a sweep's job or a resumed run takes compile=2 as true",
    ),
    Mutant(
        "loss-layout-one-way",
        "quadrl/objectives/lean.py",
        "_LAYOUTS |= {plain: functional for functional, plain in _LAYOUTS.items()}\n",
        "",
        ("tests/objectives/test_lean_path.py",),
        "a functional loss cannot load a checkpoint of the plain layout",
    ),
    Mutant(
        "alpha-is-adapts-without-is-loss",
        "quadrl/objectives/loss.py",
        "        if not self.is_loss:\n            return float(self.alpha_is)\n",
        "",
        ("tests/objectives/test_dwc_values.py",),
        "Eq. 12 moves alpha_IS although J_IS is not in the loss",
    ),
    Mutant(
        "gym-next-step-resets-twice",
        "quadrl/gym/vector.py",
        "                root.set(key, root.get(key) & going)",
        "                root.set(key, root.get(key))",
        ("tests/gym/test_vector_env.py",),
        "an ignored NextStep step that ends resets its env again (new airframe, old state)",
    ),
    Mutant(
        "bench-order-fixed",
        "benchmarks/train.py",
        "rotated(jobs, seed)",
        "rotated(jobs, 0)",
        ("tests/benchmarks/test_bench_train_order.py",),
        "the threshold benchmark runs its configurations in the same order for every seed",
    ),
    Mutant(
        "bench-goal-worst-peer",
        "benchmarks/train.py",
        "best = min(reached, key=lambda n: reached[n])",
        "best = max(reached, key=lambda n: reached[n])",
        ("tests/benchmarks/test_bench_train_goals.py",),
        "the time-to-threshold goal is judged against the slower peer, not the best one",
    ),
)


def _copy_repo(dest: Path) -> None:
    for name in COPY:
        src = ROOT / name
        if src.is_dir():
            shutil.copytree(
                src,
                dest / name,
                ignore=shutil.ignore_patterns("__pycache__", "*.pyc", ".pytest_cache"),
            )
        else:
            shutil.copy2(src, dest / name)


def _existing(paths: tuple[str, ...], root: Path) -> list[str]:
    return [p for p in dict.fromkeys(paths) if (root / p).exists()]


def _pytest(root: Path, tests: list[str], timeout: float) -> tuple[str, float, str]:
    env = {
        **os.environ,
        "PYTHONPATH": str(root),
        "WANDB_MODE": "disabled",
        "MPLBACKEND": "Agg",
        "PYTHONDONTWRITEBYTECODE": "1",
    }
    cmd = [sys.executable, "-m", "pytest", "-n", "0", "-x", "-q", "-p", "no:cacheprovider", *tests]
    t0 = time.perf_counter()
    try:
        proc = subprocess.run(
            cmd, cwd=root, env=env, capture_output=True, text=True, timeout=timeout
        )
    except subprocess.TimeoutExpired:
        return "timeout", time.perf_counter() - t0, ""
    tail = (proc.stdout + proc.stderr).strip().splitlines()
    failed = next((ln for ln in tail if ln.startswith("FAILED") or ln.startswith("ERROR")), "")
    status = "survived" if proc.returncode == 0 else "killed"
    if proc.returncode not in (0, 1):  # collection error, interrupted...: still a kill
        failed = failed or (tail[-1] if tail else f"exit {proc.returncode}")
    return status, time.perf_counter() - t0, failed


def _one(m: Mutant, root: Path, timeout: float) -> dict[str, object]:
    target = root / m.path
    original = target.read_text()
    count = original.count(m.old)
    if count != 1:
        row: dict[str, object] = {
            "id": m.id,
            "status": "stale",
            "seconds": 0.0,
            "by": f"old text found {count}x",
        }
    else:
        target.write_text(original.replace(m.old, m.new))
        try:
            status, secs, failed = _pytest(root, _existing(m.tests, root), timeout)
        finally:
            target.write_text(original)
        row = {"id": m.id, "status": status, "seconds": round(secs, 1), "by": failed}
    row |= {"module": m.path, "why": m.why}
    print(f"{row['status']:9s} {m.id:30s} {row['seconds']:6.1f} s  {row['by']}", flush=True)
    return row


def run(
    mutants: list[Mutant], timeout: float, baseline: bool, jobs: int = 1
) -> list[dict[str, object]]:
    """Each mutant in a scratch copy of the repository (one copy per worker)."""
    with tempfile.TemporaryDirectory(prefix="quadrl-mutate-") as tmp:
        roots: queue.Queue[Path] = queue.Queue()
        for j in range(max(1, jobs)):
            root = Path(tmp) / f"w{j}"
            root.mkdir()
            _copy_repo(root)
            roots.put(root)
        if baseline:
            root = roots.get()
            tests = list(dict.fromkeys(t for m in mutants for t in _existing(m.tests, root)))
            status, secs, failed = _pytest(root, tests, timeout * 4)
            print(f"baseline ({len(tests)} test paths): {status} in {secs:.0f} s {failed}")
            roots.put(root)
            if status != "survived":
                raise SystemExit("the unmutated tests do not pass: fix them first")

        def work(m: Mutant) -> dict[str, object]:
            root = roots.get()
            try:
                return _one(m, root, timeout)
            finally:
                roots.put(root)

        with ThreadPoolExecutor(max_workers=max(1, jobs)) as pool:
            return list(pool.map(work, mutants))


def markdown(rows: list[dict[str, object]]) -> str:
    counts: dict[str, int] = {}
    for r in rows:
        counts[str(r["status"])] = counts.get(str(r["status"]), 0) + 1
    head = ", ".join(f"{v} {k}" for k, v in sorted(counts.items()))
    lines = [
        f"{len(rows)} mutants: {head}.",
        "",
        "| mutant | module | bug | result | first failing test |",
        "|---|---|---|---|---|",
    ]
    for r in rows:
        by = str(r["by"]).replace("|", "\\|")
        lines.append(f"| `{r['id']}` | `{r['module']}` | {r['why']} | {r['status']} | {by} |")
    return "\n".join(lines) + "\n"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--only", nargs="+", help="mutant ids")
    ap.add_argument("--module", help="only mutants of modules under this path")
    ap.add_argument("--list", action="store_true", help="list the mutants and exit")
    ap.add_argument("--timeout", type=float, default=600.0, help="seconds per mutant")
    ap.add_argument("--no-baseline", action="store_true", help="skip the unmutated run")
    ap.add_argument("--jobs", type=int, default=1, help="mutants tested side by side")
    ap.add_argument("--markdown", type=Path, help="write the results table here")
    args = ap.parse_args()
    mutants = list(MUTANTS)
    if args.only:
        unknown = set(args.only) - {m.id for m in mutants}
        if unknown:
            raise SystemExit(f"--only: unknown mutant ids {sorted(unknown)}")
        mutants = [m for m in mutants if m.id in args.only]
    if args.module:
        mutants = [m for m in mutants if m.path.startswith(args.module)]
    if args.list:
        for m in mutants:
            print(f"{m.id:30s} {m.path:36s} {' '.join(m.tests)}\n    {m.why}")
        return
    rows = run(mutants, args.timeout, not args.no_baseline, args.jobs)
    text = markdown(rows)
    if args.markdown:
        args.markdown.write_text(text)
    print(text)
    if any(r["status"] in ("survived", "stale") for r in rows):
        raise SystemExit(1)


if __name__ == "__main__":
    main()
