"""Tune the default PID gains on the nominal airframe and report them (docs/pid_tuning.md).

Every candidate of a grid (roll and pitch share gains: the airframe is symmetric) times
every case is one run of a scenario, flown in batches by quadrl's evaluation
(:func:`quadrl.evaluation.rollout.evaluate`, float64, no resets) and scored by
:mod:`quadrl.results.metrics`, as every other evaluation is. The objective is the IAE
(trapezoid rule) summed over the nominal cases (start attitude x with / without a rotor
trim error). A candidate is feasible
when no case leaves the envelope and every case ends settled (last 2 s of 10 s inside
the 1 deg band with rates below 2 deg/s), including two gain-margin cases with the control
effectiveness halved and doubled. The IAE surface is flat near its minimum, so among the
feasible candidates within 3 % of the best the one with the slowest integrators wins.
The winner is then evaluated on the nominal airframe and across arm lengths 0.1..1.2 m.

    PYTHONPATH=. python scripts/tune_pid.py     # about a minute on one CPU core
"""

from __future__ import annotations

import argparse
import itertools
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, replace
from typing import Any

import numpy as np
import torch
from tensordict import TensorDictBase
from tensordict.nn import TensorDictModuleBase
from torchrl.envs import EnvBase, TransformedEnv
from torchrl.envs.transforms import Transform

from quadrl.config import EnvConfig
from quadrl.controllers import DEFAULT_PID_GAINS, PDController, PIDController, PIDGains
from quadrl.envs.attitude import QuadrotorAttitudeEnv
from quadrl.envs.factory import make_base_env
from quadrl.evaluation.rollout import evaluate
from quadrl.evaluation.scenarios import ScenarioConfig, ScenarioParams
from quadrl.results import metrics
from quadrl.results.scoring import MetricOptions

DURATION_S = 10.0
TAIL_S = 2.0  # steady-state window at the end of every run
BAND_DEG, RATE_BAND_DEG_S = 1.0, 2.0  # "settled" in the tail window
TOLERANCE = 0.03  # relative IAE tolerance of the tie-break
OPTIONS = MetricOptions(band_deg=BAND_DEG, settling_hold_s=0.0, steady_state_window_s=TAIL_S)
STARTS_DEG = [
    (-30.0, -20.0, -10.0),
    (-15.0, -10.0, -10.0),
    (-30.0, -30.0, -30.0),
    (20.0, 25.0, 15.0),
]
TRIM = (0.03, 0.0, 0.0, -0.03)  # throttle offsets of rotors 1..4 in the disturbed cases
MARGIN_SCALES = (0.5, 2.0)  # control-effectiveness factors of the gain-margin cases
GRID = {  # ((roll = pitch values), (yaw values)); |k_p| <= 4 keeps sqrt(b k_p) <= omega_s / 10
    "k_p": ((-2.0, -3.0, -4.0), (-3.0, -4.0, -6.0, -8.0)),
    "k_i": ((-1.0, -2.0, -4.0, -8.0, -16.0), (-1.0, -2.0, -4.0, -8.0, -16.0)),
    "k_d": ((-0.15, -0.2, -0.25, -0.3), (-0.35, -0.5, -0.7, -1.0)),
}
ARM_LENGTHS = [round(0.1 * i, 1) for i in range(1, 13)]


class RotorTrim(Transform):
    """Adds a constant offset to the commanded throttles: a mis-trimmed rotor (disturbance)."""

    def __init__(self, offset: torch.Tensor) -> None:
        super().__init__(in_keys_inv=["action"], out_keys_inv=["action"])
        self.offset = offset  # (N, 4)

    def _inv_call(self, tensordict: TensorDictBase) -> TensorDictBase:
        tensordict.set("action", tensordict.get("action") + self.offset)  # env clips to [0, 1]
        return tensordict


@dataclass
class Trimmed:
    """An evaluation controller (:class:`~quadrl.evaluation.controllers.EvalController`):
    a control law on the bare env, with a constant rotor trim per run.

    Args:
        make_law: builds the law from the bare env (its lift, dt, device).
        trims: ``(R, 4)`` throttle offsets, one row per run of the scenario.
        label: name in the printout.
    """

    make_law: Callable[[QuadrotorAttitudeEnv], TensorDictModuleBase]
    trims: torch.Tensor
    label: str

    def make_env(
        self, env_cfg: EnvConfig, num_envs: int, device: str | torch.device, **kwargs: Any
    ) -> EnvBase:
        env = make_base_env(env_cfg, device, num_envs=num_envs, validate_actions=False, **kwargs)
        return TransformedEnv(env, RotorTrim(self.trims.to(env.device, env.state_dtype)))

    def make_policy(self, env: EnvBase) -> TensorDictModuleBase:
        return self.make_law(env.base_env).to(env.device)  # type: ignore[attr-defined]


def pid_law(gains: PIDGains | list[PIDGains]) -> Callable[[QuadrotorAttitudeEnv], PIDController]:
    return lambda base: PIDController(gains, total_lift=base.total_lift, dt=base.params.dt)


def pd_law(base: QuadrotorAttitudeEnv) -> PDController:
    return PDController("param_iii", total_lift=base.total_lift)


def scenario(
    starts: Sequence[Sequence[float]], arms: list[float], yaw_coeffs: list[float] | None = None
) -> ScenarioConfig:
    """Run ``i``: start ``starts[i]``, arm length ``arms[i]`` (and yaw coefficient), 10 s."""
    params = ScenarioParams(yaw_coeff=yaw_coeffs)
    return ScenarioConfig(
        name="pid_tuning",
        initial_attitude_deg=[list(s) for s in starts],
        arm_length=arms,
        params=params,
        combine="zip",
        duration_s=DURATION_S,
    )


def run(
    controller: Trimmed, sc: ScenarioConfig, env_cfg: EnvConfig | None = None
) -> dict[str, np.ndarray]:
    """Fly ``sc`` with quadrl's evaluation; per-run scores from :mod:`quadrl.results`
    (errors in deg, IAE in deg s by the trapezoid rule; NaN for a run that left the
    envelope)."""
    res = evaluate(controller, sc, env_cfg or EnvConfig(), options=OPTIONS)
    t, m = res.trajectories, res.metrics
    tail = metrics.final_window(t.time.size, t.dt, TAIL_S)  # the last 2 s
    err = metrics.mask_after_exit(t.error_deg, t.alive)
    rate_peak = metrics.peak_rate(t.rates_deg[:, tail], t.alive[:, tail]).max(axis=1)
    with np.errstate(invalid="ignore"):
        tail_peak = np.abs(err[:, tail]).max(axis=(1, 2))
        settled = m["settled"].astype(bool) & (rate_peak < RATE_BAND_DEG_S)
    return {
        "iae": m["iae_deg_s"],
        "settle_s": m["settling_time_s"].max(axis=1),
        "ss": m["steady_state_mae_deg"],
        "tail_peak": tail_peak,
        "tail_rate_peak": rate_peak,
        "exited": t.left_envelope,
        "settled": settled,
    }


Case = tuple[tuple[float, float, float], tuple[float, float, float, float], float]


def cases() -> list[Case]:
    """(start deg, trim, effectiveness scale): nominal cases first, then gain-margin cases."""
    nominal = [(s, t, 1.0) for s in STARTS_DEG for t in ((0.0,) * 4, TRIM)]
    margin = [(s, TRIM, g) for s in (STARTS_DEG[0], STARTS_DEG[3]) for g in MARGIN_SCALES]
    return nominal + margin


def grid() -> list[PIDGains]:
    axes = [GRID[k] for k in ("k_p", "k_i", "k_d")]
    out = []
    for rp in itertools.product(*(a[0] for a in axes)):
        for yaw in itertools.product(*(a[1] for a in axes)):
            p, i, d = ((rp[j], rp[j], yaw[j]) for j in range(3))
            if all(i[a] * d[a] <= p[a] ** 2 / 4 for a in range(3)):  # real controller zeros
                out.append(PIDGains(k_p=p, k_i=i, k_d=d))
    return out


def tune(chunk: int = 512) -> PIDGains:
    """Grid search; the grid is flown ``chunk`` candidates at a time (float64 runs do not
    depend on their batch, so chunking changes no number; it bounds the memory)."""
    cand, cs = grid(), cases()
    c, m = len(cand), len(cs)
    p = EnvConfig().params
    t0 = time.perf_counter()
    parts = []
    for lo in range(0, c, chunk):
        block = cand[lo : lo + chunk]
        sc = scenario(
            [x[0] for x in cs] * len(block),
            [p.arm_length * x[2] for x in cs] * len(block),
            [p.yaw_coeff * x[2] for x in cs] * len(block),
        )
        trims = torch.tensor([x[1] for x in cs]).repeat(len(block), 1)
        parts.append(run(Trimmed(pid_law([g for g in block for _ in range(m)]), trims, "pid"), sc))
    res = {k: np.concatenate([r[k] for r in parts]) for k in parts[0]}
    print(
        f"grid: {c} candidates x {m} cases = {c * m} envs, rollout {time.perf_counter() - t0:.1f} s"
    )
    nominal = np.array([x[2] == 1.0 for x in cs])
    cost = res["iae"].sum(-1).reshape(c, m)[:, nominal].sum(-1)
    ok_nominal = res["settled"].reshape(c, m)[:, nominal].all(-1)
    ok = np.asarray(res["settled"].reshape(c, m).all(-1))
    print(
        f"feasible: {int(ok_nominal.sum())} on the nominal cases, "
        f"{int(ok.sum())} with the margin cases too"
    )
    if not bool(ok.any()):
        raise RuntimeError("no feasible candidate in the grid")
    for name, mask in (("nominal cases only", ok_nominal), ("with gain margin", ok)):
        j = int(np.where(mask, cost, np.inf).argmin())
        print(f"  lowest IAE, {name}: {cost[j]:.2f} deg s  {cand[j]}")
    best = float(cost[ok].min())
    near = [j for j in range(c) if bool(ok[j]) and float(cost[j]) <= (1 + TOLERANCE) * best]
    j = min(near, key=lambda j: (sum(abs(v) for v in cand[j].k_i), float(cost[j])))
    print(
        f"  chosen ({len(near)} within {TOLERANCE:.0%}, slowest integrators): "
        f"{cost[j]:.2f} deg s  {cand[j]}"
    )
    return cand[j]


def report(title: str, res: dict[str, np.ndarray], labels: list[str]) -> None:
    print(
        f"{title}\n  {'case':30s} IAE deg s (r/p/y)  |e| last 2 s (r/p/y)  peak  rate_pk "
        "settle_s exited"
    )
    for j, lab in enumerate(labels):
        iae, ss = res["iae"][j].tolist(), res["ss"][j].tolist()
        print(
            f"  {lab:30s} {iae[0]:5.2f} {iae[1]:5.2f} {iae[2]:5.2f}  "
            f"{ss[0]:6.3f} {ss[1]:6.3f} {ss[2]:6.3f}  {res['tail_peak'][j]:5.2f} "
            f"{res['tail_rate_peak'][j]:7.2f} {res['settle_s'][j]:6.2f}   {bool(res['exited'][j])}"
        )


def evaluate_gains(gains: PIDGains) -> None:
    nominal = [x for x in cases() if x[2] == 1.0]
    p = EnvConfig().params
    sc = scenario([x[0] for x in nominal], [p.arm_length] * len(nominal))
    trims = torch.tensor([x[1] for x in nominal])
    labels = [f"{tuple(int(v) for v in x[0])} trim={x[1] != (0.0,) * 4}" for x in nominal]
    for law, name in ((pid_law(gains), "PID"), (pd_law, "PD param_iii")):
        res = run(Trimmed(law, trims, name), sc)
        report(f"nominal airframe (L = {p.arm_length} m), {name}", res, labels)


def arm_sweep(gains: PIDGains, integrator: str, substeps: int) -> None:
    """Robustness case I: arm length 0.1..1.2 m, inertia and mass unchanged."""
    n = len(ARM_LENGTHS)
    env_cfg = EnvConfig()
    env_cfg = replace(
        env_cfg, params=replace(env_cfg.params, integrator=integrator, substeps=substeps)
    )
    sc = scenario([STARTS_DEG[1]] * n, list(ARM_LENGTHS))
    labels = [f"L={a:.1f} m" for a in ARM_LENGTHS]
    for law, name in ((pid_law(gains), "PID"), (pd_law, "PD param_iii")):
        report(
            f"arm sweep, start {STARTS_DEG[1]}, {integrator} x{substeps}, {name}",
            run(Trimmed(law, torch.zeros(n, 4), name), sc, env_cfg),
            labels,
        )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--skip-tune", action="store_true", help="evaluate DEFAULT_PID_GAINS only")
    args = parser.parse_args()
    # (N, 3) tensors are too small for intra-op threads: on a busy 2-core machine two threads
    # spin-wait and ran the grid ~10x slower than one.
    torch.set_num_threads(1)
    t0 = time.perf_counter()
    gains = DEFAULT_PID_GAINS if args.skip_tune else tune()
    if gains != DEFAULT_PID_GAINS:
        print(f"note: the tuned gains differ from DEFAULT_PID_GAINS = {DEFAULT_PID_GAINS}")
    evaluate_gains(gains)
    arm_sweep(gains, "euler", 1)
    arm_sweep(gains, "rk4", 10)
    print(f"total {time.perf_counter() - t0:.1f} s")


if __name__ == "__main__":
    main()
