"""Tune the default PID gains on the nominal airframe and report them (docs/pid_tuning.md).

One batched rollout holds every candidate of a grid (roll and pitch share gains: the
airframe is symmetric) times every case. The objective is the IAE summed over the
nominal cases (start attitude x with / without a rotor trim error). A candidate is feasible
when no case leaves the envelope and every case ends settled (last 2 s of 10 s inside
the 1 deg band with rates below 2 deg/s), including two gain-margin cases with the control
effectiveness halved and doubled. The IAE surface is flat near its minimum, so among the
feasible candidates within 3 % of the best the one with the slowest integrators wins.
The winner is then evaluated on the nominal airframe and across arm lengths 0.1..1.2 m.

    PYTHONPATH=. python scripts/tune_pid.py     # about 10-20 s on one CPU core
"""

from __future__ import annotations

import argparse
import itertools
import time

import torch
from tensordict import TensorDictBase
from torchrl.envs import TransformedEnv
from torchrl.envs.transforms import Transform

from quadrl import keys
from quadrl.controllers import DEFAULT_PID_GAINS, PDController, PIDController, PIDGains
from quadrl.dynamics import QuadrotorParams
from quadrl.envs.attitude import QuadrotorAttitudeEnv

DURATION_S = 10.0
TAIL_S = 2.0  # steady-state window at the end of every run
BAND_DEG, RATE_BAND_DEG_S = 1.0, 2.0  # "settled" in the tail window
TOLERANCE = 0.03  # relative IAE tolerance of the tie-break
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


def make_env(starts: torch.Tensor, trims: torch.Tensor, params: QuadrotorParams) -> TransformedEnv:
    env = QuadrotorAttitudeEnv(
        starts.shape[0],
        params=params,
        episode_length_s=DURATION_S,
        initial_attitude_deg=starts,
        validate_actions=False,
        seed=0,
    )
    return TransformedEnv(env, RotorTrim(trims))


def scaled(scale: torch.Tensor) -> QuadrotorParams:
    """Nominal airframe with the roll, pitch and yaw control effectiveness times ``scale``."""
    p = QuadrotorParams()
    return p.replace(arm_length=p.arm_length * scale, yaw_coeff=p.yaw_coeff * scale)


@torch.no_grad()
def run(env: TransformedEnv, policy: torch.nn.Module) -> dict[str, torch.Tensor]:
    """Roll out ``DURATION_S``; per-env metrics, errors in deg (IAE in deg s)."""
    dt = env.base_env.params.dt
    steps, tail = round(DURATION_S / dt), round(TAIL_S / dt)
    n = env.batch_size[0]
    iae, ss = torch.zeros(n, 3), torch.zeros(n, 3)
    peak, rate_peak, last_out = torch.zeros(n), torch.zeros(n), torch.zeros(n)
    exited = torch.zeros(n, dtype=torch.bool)
    td = env.reset()
    for k in range(1, steps + 1):
        td, nxt = env.step_and_maybe_reset(policy(td))
        err = (td["next", keys.ATTITUDE] - td["next", keys.DESIRED_ATTITUDE]).rad2deg().abs()
        exited |= td["next", "terminated"].squeeze(-1)
        iae += err * dt
        last_out = torch.where(err.amax(-1) > BAND_DEG, float(k), last_out)
        if k > steps - tail:
            ss += err / tail
            peak = torch.maximum(peak, err.amax(-1))
            rate_peak = torch.maximum(rate_peak, td["next", keys.RATES].rad2deg().abs().amax(-1))
        td = nxt
    settled = ~exited & (peak < BAND_DEG) & (rate_peak < RATE_BAND_DEG_S)
    return {
        "iae": iae,
        "settle_s": last_out * dt,
        "ss": ss,
        "tail_peak": peak,
        "tail_rate_peak": rate_peak,
        "exited": exited,
        "settled": settled,
    }


def cases() -> list[tuple[tuple[float, ...], tuple[float, ...], float]]:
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


def tune() -> PIDGains:
    cand, cs = grid(), cases()
    c, m = len(cand), len(cs)
    env = make_env(
        torch.tensor([x[0] for x in cs]).repeat(c, 1),
        torch.tensor([x[1] for x in cs]).repeat(c, 1),
        scaled(torch.tensor([x[2] for x in cs]).repeat(c)),
    )
    pid = PIDController([g for g in cand for _ in range(m)])
    t0 = time.perf_counter()
    res = run(env, pid)
    print(
        f"grid: {c} candidates x {m} cases = {c * m} envs, rollout {time.perf_counter() - t0:.1f} s"
    )
    nominal = torch.tensor([x[2] == 1.0 for x in cs])
    cost = res["iae"].sum(-1).view(c, m)[:, nominal].sum(-1)
    ok_nominal = res["settled"].view(c, m)[:, nominal].all(-1)
    ok = res["settled"].view(c, m).all(-1)
    print(
        f"feasible: {int(ok_nominal.sum())} on the nominal cases, "
        f"{int(ok.sum())} with the margin cases too"
    )
    if not bool(ok.any()):
        raise RuntimeError("no feasible candidate in the grid")
    for name, mask in (("nominal cases only", ok_nominal), ("with gain margin", ok)):
        j = int(torch.where(mask, cost, torch.inf).argmin())
        print(f"  lowest IAE, {name}: {cost[j]:.2f} deg s  {cand[j]}")
    best = float(cost[ok].min())
    near = [j for j in range(c) if bool(ok[j]) and float(cost[j]) <= (1 + TOLERANCE) * best]
    j = min(near, key=lambda j: (sum(abs(v) for v in cand[j].k_i), float(cost[j])))
    print(
        f"  chosen ({len(near)} within {TOLERANCE:.0%}, slowest integrators): "
        f"{cost[j]:.2f} deg s  {cand[j]}"
    )
    return cand[j]


def report(title: str, res: dict[str, torch.Tensor], labels: list[str]) -> None:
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


def evaluate(gains: PIDGains) -> None:
    nominal = [x for x in cases() if x[2] == 1.0]
    starts, trims = torch.tensor([x[0] for x in nominal]), torch.tensor([x[1] for x in nominal])
    labels = [f"{tuple(int(v) for v in x[0])} trim={x[1] != (0.0,) * 4}" for x in nominal]
    for name, pol in (("PID", PIDController(gains)), ("PD param_iii", PDController("param_iii"))):
        res = run(make_env(starts, trims, QuadrotorParams()), pol)
        report(f"nominal airframe (L = 0.31 m), {name}", res, labels)


def arm_sweep(gains: PIDGains, integrator: str, substeps: int) -> None:
    """Robustness case I: arm length 0.1..1.2 m, inertia and mass unchanged."""
    n = len(ARM_LENGTHS)
    params = QuadrotorParams(
        arm_length=torch.tensor(ARM_LENGTHS), integrator=integrator, substeps=substeps
    )
    labels = [f"L={a:.1f} m" for a in ARM_LENGTHS]
    for name, pol in (("PID", PIDController(gains)), ("PD param_iii", PDController("param_iii"))):
        env = make_env(torch.tensor([STARTS_DEG[1]]).repeat(n, 1), torch.zeros(n, 4), params)
        report(
            f"arm sweep, start {STARTS_DEG[1]}, {integrator} x{substeps}, {name}",
            run(env, pol),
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
    evaluate(gains)
    arm_sweep(gains, "euler", 1)
    arm_sweep(gains, "rk4", 10)
    print(f"total {time.perf_counter() - t0:.1f} s")


if __name__ == "__main__":
    main()
