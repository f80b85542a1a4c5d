"""Tune the default PID gains on the nominal airframe and report them (docs/pid_tuning.md).

One batched rollout holds every candidate of a grid (roll and pitch share gains, the
airframe is symmetric) times every case (start attitude x with/without a rotor trim
error). A candidate is feasible when no case leaves the envelope and every case stays in
the 1 deg band over the last 2 s of 10 s; the feasible one with the lowest summed IAE wins.
The winner is then evaluated on the nominal airframe and across arm lengths 0.1..1.2 m.

    python scripts/tune_pid.py            # about 20 s on 2 CPU cores
"""

from __future__ import annotations

import argparse
import itertools
import math
import time

import torch
from tensordict import TensorDictBase
from torchrl.envs import TransformedEnv
from torchrl.envs.transforms import Transform

from quadrl import keys
from quadrl.controllers import PDController, PIDController, PIDGains
from quadrl.dynamics import QuadrotorParams
from quadrl.envs.attitude import QuadrotorAttitudeEnv

DURATION_S = 10.0
BAND_DEG = 1.0  # settling band
TAIL_S = 2.0  # steady-state window at the end of the run
STARTS_DEG = [(-30.0, -20.0, -10.0), (-15.0, -10.0, -10.0), (-30.0, -30.0, -30.0), (20.0, 25.0, 15.0)]
TRIM = (0.03, 0.0, 0.0, -0.03)  # rotor throttle offsets of the disturbed cases
GRID = {  # (roll = pitch, yaw) values of each gain
    "k_p": ((-1.0, -1.5, -2.0, -3.0, -4.0), (-1.0, -2.0, -3.0, -4.0, -6.0)),
    "k_i": ((-0.5, -1.0, -2.0, -4.0), (-0.5, -1.0, -2.0, -4.0)),
    "k_d": ((-0.1, -0.15, -0.2, -0.25, -0.3), (-0.2, -0.35, -0.5, -0.7)),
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


def make_env(starts: torch.Tensor, trims: torch.Tensor, params: QuadrotorParams) -> TransformedEnv:
    env = QuadrotorAttitudeEnv(
        starts.shape[0], params=params, episode_length_s=DURATION_S,
        initial_attitude_deg=starts, validate_actions=False, seed=0,
    )
    return TransformedEnv(env, RotorTrim(trims))


@torch.no_grad()
def run(env: TransformedEnv, policy: torch.nn.Module) -> dict[str, torch.Tensor]:
    """Roll out ``DURATION_S`` and return per-env metrics (errors in deg)."""
    dt = env.base_env.params.dt
    steps, tail = round(DURATION_S / dt), round(TAIL_S / dt)
    n = env.batch_size[0]
    iae, ss, peak = torch.zeros(n, 3), torch.zeros(n, 3), torch.zeros(n)
    last_out, exited = torch.zeros(n), torch.zeros(n, dtype=torch.bool)
    td = env.reset()
    for k in range(1, steps + 1):
        td, nxt = env.step_and_maybe_reset(policy(td))
        err = (td["next", keys.ATTITUDE] - td["next", keys.DESIRED_ATTITUDE]).rad2deg().abs()
        exited |= td["next", "terminated"].squeeze(-1)
        td = nxt
        iae += err * dt
        last_out = torch.where(err.amax(-1) > BAND_DEG, float(k), last_out)
        if k > steps - tail:
            ss += err / tail
            peak = torch.maximum(peak, err.amax(-1))
    return {"iae": iae, "settle_s": last_out * dt, "ss": ss, "tail_peak": peak, "exited": exited}


def cases(trim_too: bool = True) -> tuple[torch.Tensor, torch.Tensor]:
    trims = [(0.0,) * 4, TRIM] if trim_too else [(0.0,) * 4]
    pairs = list(itertools.product(STARTS_DEG, trims))
    return torch.tensor([p[0] for p in pairs]), torch.tensor([p[1] for p in pairs])


def grid() -> list[PIDGains]:
    out = []
    axes = [GRID[k] for k in ("k_p", "k_i", "k_d")]
    for rp in itertools.product(*(a[0] for a in axes)):
        for yaw in itertools.product(*(a[1] for a in axes)):
            p, i, d = ((rp[j], rp[j], yaw[j]) for j in range(3))
            out.append(PIDGains(k_p=p, k_i=i, k_d=d))
    return out


def tune() -> PIDGains:
    cand = grid()
    starts, trims = cases()
    c, m = len(cand), starts.shape[0]
    env = make_env(starts.repeat(c, 1), trims.repeat(c, 1), QuadrotorParams())
    pid = PIDController([g for g in cand for _ in range(m)])
    t0 = time.perf_counter()
    res = run(env, pid)
    print(f"grid: {c} candidates x {m} cases = {c * m} envs, rollout {time.perf_counter() - t0:.1f} s")
    ok = (~res["exited"] & (res["tail_peak"] < BAND_DEG)).view(c, m).all(-1)
    cost = res["iae"].sum(-1).view(c, m).sum(-1)
    cost = torch.where(ok, cost, math.inf)
    order = cost.argsort()
    print(f"feasible: {int(ok.sum())} of {c}; best five (summed IAE over {m} cases, deg s):")
    for j in order[:5].tolist():
        print(f"  {cost[j]:8.2f}  {cand[j]}")
    if not bool(ok.any()):
        raise RuntimeError("no feasible candidate in the grid")
    return cand[int(order[0])]


def report(name: str, res: dict[str, torch.Tensor], labels: list[str]) -> None:
    print(f"{name}: IAE (deg s, roll/pitch/yaw) | settle <{BAND_DEG} deg (s) | "
          f"mean |e| last {TAIL_S:g} s (deg) | peak last {TAIL_S:g} s | exited")
    for j, lab in enumerate(labels):
        iae, ss = res["iae"][j].tolist(), res["ss"][j].tolist()
        print(f"  {lab:34s} {iae[0]:5.2f} {iae[1]:5.2f} {iae[2]:5.2f} | {res['settle_s'][j]:5.2f} | "
              f"{ss[0]:.3f} {ss[1]:.3f} {ss[2]:.3f} | {res['tail_peak'][j]:6.3f} | "
              f"{bool(res['exited'][j])}")


def evaluate(gains: PIDGains) -> None:
    starts, trims = cases()
    labels = [f"{tuple(int(v) for v in s.tolist())} trim={bool(t.abs().sum() > 0)}"
              for s, t in zip(starts, trims, strict=True)]
    for name, pol in (("PID", PIDController(gains)), ("PD param_iii", PDController("param_iii"))):
        report(f"nominal L=0.31 m, {name}", run(make_env(starts, trims, QuadrotorParams()), pol), labels)


def arm_sweep(gains: PIDGains, integrator: str, substeps: int) -> None:
    arms = torch.tensor(ARM_LENGTHS)
    n = len(ARM_LENGTHS)
    params = QuadrotorParams(arm_length=arms, integrator=integrator, substeps=substeps)
    starts = torch.tensor([STARTS_DEG[1]]).repeat(n, 1)
    env_fn = lambda: make_env(starts, torch.zeros(n, 4), params)  # noqa: E731
    labels = [f"L={a:.1f} m" for a in ARM_LENGTHS]
    for name, pol in (("PID", PIDController(gains)), ("PD param_iii", PDController("param_iii"))):
        report(f"arm sweep ({integrator} x{substeps}), start {STARTS_DEG[1]}, {name}",
               run(env_fn(), pol), labels)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--skip-tune", action="store_true", help="evaluate the default gains only")
    args = parser.parse_args()
    torch.set_num_threads(min(2, torch.get_num_threads()))
    if args.skip_tune:
        from quadrl.controllers.pid import DEFAULT_PID_GAINS as gains
    else:
        gains = tune()
    print(f"chosen: {gains}")
    evaluate(gains)
    arm_sweep(gains, "euler", 1)
    arm_sweep(gains, "rk4", 10)


if __name__ == "__main__":
    main()
