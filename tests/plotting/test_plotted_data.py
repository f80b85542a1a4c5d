"""The figures draw exactly their source data: read back through matplotlib's artists."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from matplotlib.collections import PolyCollection
from matplotlib.colors import to_rgba
from omegaconf import OmegaConf

from quadrl.config import TrainConfig
from quadrl.plotting import bars, responses, robustness, training
from quadrl.results.io import Trajectories, read_summary, run_metric, write_json
from quadrl.results.scoring import EvalResult, compute_metrics

DT = 0.02


def _traj(
    controller: str,
    attitude: np.ndarray,
    arms: list[float],
    scenario: str = "s",
    exit_at: dict[int, int] | None = None,
) -> Trajectories:
    """``attitude`` ``(R, T+1, 3)`` deg; ``exit_at``: run -> first sample outside."""
    r, n, _ = attitude.shape
    alive = np.ones((r, n), dtype=bool)
    for run, k in (exit_at or {}).items():
        alive[run, k:] = False
    return Trajectories(
        controller=controller,
        scenario=scenario,
        dt=DT,
        angle_limit_deg=45.0,
        time=np.arange(n) * DT,
        attitude_deg=attitude,
        desired_deg=np.zeros_like(attitude),
        rates_deg=np.zeros_like(attitude),
        applied_action=np.full((r, n - 1, 4), 0.5),
        alive=alive,
        arm_length=np.array(arms, dtype=float),
        initial_attitude_deg=attitude[:, 0, :].copy(),
        hover_throttle=np.full(r, 0.5),
    )


def _decay(start: list[float], tau: float, n: int = 201) -> np.ndarray:
    t = np.arange(n)[:, None] * DT
    return np.asarray(start, dtype=float)[None, :] * np.exp(-t / tau)


def _save(tmp: Path, name: str, traj: Trajectories, seeds: list[int] | None = None) -> Path:
    res = EvalResult(traj, compute_metrics(traj), {"name": traj.scenario})
    summary = res.summary()
    if seeds is not None:  # what combine_seeds writes: one run per seed and condition
        for rec, seed in zip(summary["runs"], seeds, strict=True):
            rec["seed"] = seed
    traj.save(tmp / name / "trajectories.npz")
    write_json(tmp / name / "summary.json", summary)
    return tmp / name


# ------------------------------------------------------------------ training curves
def _run(root: Path, name: str, loss: str, values: np.ndarray, steps: np.ndarray) -> Path:
    run = root / name
    d = run / "logs" / "train" / "scalars"
    d.mkdir(parents=True)
    rows = "".join(f"{int(s)},{v}\n" for s, v in zip(steps, values, strict=True))
    (d / "return_mean.csv").write_text(rows)
    cfg = OmegaConf.structured(TrainConfig())
    cfg.algo.loss = loss
    OmegaConf.save(cfg, run / "config.yaml")
    return run


def test_training_curves_draw_every_logged_point_of_a_short_run(tmp_path):
    steps = np.arange(1, 11) * 4096.0
    a = -100 + np.arange(10.0) ** 2
    b = a + 4.0
    runs = {"dwc": [_run(tmp_path, "r0", "dwc", a, steps), _run(tmp_path, "r1", "dwc", b, steps)]}
    fig = training.training_figure(runs, ("return_mean",))
    ax = fig.axes[0]
    (line,) = ax.get_lines()
    np.testing.assert_array_equal(line.get_xdata(), steps)  # all 10 points, not one block
    np.testing.assert_allclose(line.get_ydata(), (a + b) / 2)
    assert line.get_marker() == "o"  # a short run shows its points
    band = next(c for c in ax.collections if isinstance(c, PolyCollection))
    ys = band.get_paths()[0].vertices[:, 1]
    std = np.full(10, np.std([0.0, 4.0], ddof=1))
    assert ys.min() == pytest.approx(((a + b) / 2 - std).min())
    assert ys.max() == pytest.approx(((a + b) / 2 + std).max())
    assert "every logged point" in fig.get_suptitle()
    # smoothing is optional and said in the title
    fig = training.training_figure(runs, ("return_mean",), smooth=3)
    y = fig.axes[0].get_lines()[0].get_ydata()
    np.testing.assert_allclose(y, training.trailing_mean((a + b) / 2, 3))
    np.testing.assert_allclose(y[2], ((a + b) / 2)[:3].mean())
    assert "trailing mean over 3 points" in fig.get_suptitle()


# ------------------------------------------------------------------ responses
def test_seeds_are_drawn_as_median_and_band(tmp_path):
    files = [
        _save(
            tmp_path, f"ppo{s}", _traj("ppo", _decay([-30, -20, -10], 0.2 + 0.1 * s)[None], [0.31])
        )
        for s in range(3)
    ]
    files.append(_save(tmp_path, "pid", _traj("pid", _decay([-30, -20, -10], 0.5)[None], [0.31])))
    fig = responses.responses_figure(files, inset=False)
    ax = fig.axes[1]  # pitch
    lines = {ln.get_label(): ln for ln in ax.get_lines()}
    seeds = np.stack([_decay([-30, -20, -10], 0.2 + 0.1 * s)[:, 1] for s in range(3)])
    med = next(v for k, v in lines.items() if k.startswith("ppo (median"))
    assert med.get_label() == "ppo (median, min-max band of 3 seeds)"
    np.testing.assert_allclose(med.get_ydata(), np.median(seeds, axis=0))
    np.testing.assert_allclose(lines["pid"].get_ydata(), _decay([-30, -20, -10], 0.5)[:, 1])
    band = ax.collections[0].get_paths()[0].vertices[:, 1]
    assert band.min() == pytest.approx(seeds.min()) and band.max() == pytest.approx(seeds.max())
    legend = [t.get_text() for t in fig.axes[2].get_legend().get_texts()]
    assert legend == ["ppo (median, min-max band of 3 seeds)", "pid", "target"]


def _solid_traces(ax) -> list:
    return [ln for ln in ax.get_lines() if ln.get_linestyle() == "-" and len(ln.get_xdata()) > 1]


def test_runs_on_several_airframes_are_small_multiples(tmp_path):
    # Fig. 10: one row per arm length, each controller's run of that airframe in its
    # colour; not every airframe's trace overlaid in one panel
    arms = [0.1, 0.6, 1.2]
    att = np.stack([_decay([-15, -10, -10], 0.1 + 0.2 * k) for k in range(3)])
    pid = _save(tmp_path, "pid", _traj("pid", att, arms, exit_at={2: 150}))
    ppo = _save(tmp_path, "ppo", _traj("ppo", 0.5 * att, arms))
    fig = responses.responses_figure([pid, ppo], inset=False)
    panels = [ax for ax in fig.axes if ax.get_title()]
    assert len(panels) == 9  # 3 airframes x 3 axes, no colour bar
    for k, arm in enumerate(arms):
        for a in range(3):
            ax = panels[3 * k + a]
            assert f"L = {arm:g} m" in ax.get_title()
            lines = _solid_traces(ax)
            assert [ln.get_label() for ln in lines] == ["pid", "ppo"]
            expect = np.where(np.arange(201) < (150 if k == 2 else 201), att[k, :, a], np.nan)
            np.testing.assert_allclose(lines[0].get_ydata(), expect)
            np.testing.assert_allclose(lines[1].get_ydata(), 0.5 * att[k, :, a])
            assert lines[0].get_color() != lines[1].get_color()
    # the run that left the envelope ends at its last inside sample, marked x
    marks = [ln for ln in panels[6].get_lines() if ln.get_marker() == "x"]
    assert len(marks) == 1 and marks[0].get_xdata()[0] == pytest.approx(149 * DT)
    # one legend for the rows that repeat it
    assert sum(ax.get_legend() is not None for ax in fig.axes) == 1


def test_several_starts_on_an_airframe_are_a_median_and_band(tmp_path):
    # two starts on each of two airframes (and a swept lag): per panel the median of the
    # two runs with their min-max band; only the varying field names the row
    att = np.stack([_decay([-15, -10, -10], tau) for tau in (0.1, 0.3, 0.2, 0.4)])
    traj = _traj("pd", att, [0.3, 0.3, 0.9, 0.9])
    traj.params = {"motor_tau_rise": np.array([0.02, 0.02, 0.02, 0.02])}
    path = _save(tmp_path, "pd", traj)
    fig = responses.responses_figure([path], inset=False)
    panels = [ax for ax in fig.axes if ax.get_title()]
    assert len(panels) == 6
    assert "motor_tau_rise" not in panels[0].get_title()  # the same on every run
    for k in range(2):
        ax = panels[3 * k]
        (line,) = _solid_traces(ax)
        assert line.get_label() == "pd (median, min-max band of 2 runs)"
        np.testing.assert_allclose(line.get_ydata(), np.median(att[2 * k : 2 * k + 2, :, 0], 0))
        band = ax.collections[0].get_paths()[0].vertices[:, 1]
        assert band.min() == pytest.approx(att[2 * k : 2 * k + 2, :, 0].min())


def test_many_airframes_are_pooled_into_one_row(tmp_path, monkeypatch):
    monkeypatch.setattr(responses, "MAX_AIRFRAME_ROWS", 2)
    arms = [0.1, 0.6, 1.2]
    att = np.stack([_decay([-15, -10, -10], 0.1 + 0.2 * k) for k in range(3)])
    fig = responses.responses_figure([_save(tmp_path, "pid", _traj("pid", att, arms))])
    panels = [ax for ax in fig.axes if ax.get_title()]
    assert len(panels) == 3 and "all 3 airframes" in panels[0].get_title()
    (line,) = _solid_traces(panels[0])
    np.testing.assert_allclose(line.get_ydata(), np.median(att[:, :, 0], 0))


def test_starts_on_one_airframe_get_a_colour_each(tmp_path):
    starts = [[-5, -5, -5], [-15, -10, -10], [-30, -20, -10]]
    att = np.stack([_decay(s, 0.2) for s in starts])
    path = _save(tmp_path, "pid", _traj("pid", att, [0.31] * 3))
    fig = responses.responses_figure([path], inset=False)
    traces = _solid_traces(fig.axes[0])
    assert len(traces) == 3
    for k, ln in enumerate(traces):
        np.testing.assert_allclose(ln.get_ydata(), att[k, :, 0])
    assert len({ln.get_color() for ln in traces}) == 3  # told apart by colour
    assert fig.axes[-1].get_ylabel() == "|initial attitude| [deg]"


def test_a_short_transient_gets_a_zoomed_inset(tmp_path):
    path = _save(tmp_path, "pd", _traj("pd", _decay([-30, -20, -10], 0.05)[None], [0.31]))
    fig = responses.responses_figure([path])
    ax = fig.axes[0]
    (inset,) = ax.child_axes
    lo, hi = inset.get_xlim()
    assert lo == 0 and 0 < hi <= 0.3 * 4.0
    np.testing.assert_allclose(inset.get_lines()[0].get_ydata(), ax.get_lines()[0].get_ydata())
    assert not responses.responses_figure([path], inset=False).axes[0].child_axes
    slow = _save(tmp_path, "slow", _traj("slow", _decay([-30, -20, -10], 2.0)[None], [0.31]))
    assert not responses.responses_figure([slow]).axes[0].child_axes  # nothing to zoom on


# ------------------------------------------------------------------ robustness map
def test_robustness_map_cells_are_the_settling_times(tmp_path):
    arms = [0.2, 0.8, 0.2, 0.8]
    starts = [[-10, -10, -10], [-10, -10, -10], [-30, -30, -30], [-30, -30, -30]]
    att = np.stack([_decay(s, 0.1) for s in starts])
    att[1, 1:, 0] = 5 * np.sin(np.arange(1, 201))  # never settles, stays inside
    att[3, 100:, 0] = -50.0  # leaves the envelope
    path = _save(tmp_path, "pd", _traj("pd", att, arms, exit_at={3: 100}))
    s = read_summary(path / "summary.json")
    t = run_metric(s, "settling_time_s").max(axis=1)
    fig = robustness.robustness_figure([path])
    ax = fig.axes[0]
    img = ax.get_images()[0].get_array()
    # rows: starts by magnitude; columns: arm lengths
    expect = np.array([[t[0], np.inf], [t[2], np.inf]])
    np.testing.assert_allclose(np.ma.filled(img, np.inf), expect)
    assert img.mask.tolist() == [[False, True], [False, True]]
    x = [ln for ln in ax.get_lines() if ln.get_marker() == "x"][0]
    assert list(x.get_xdata()) == [1] and list(x.get_ydata()) == [1]  # the run that left
    labels = [t.get_text() for t in fig.legends[0].get_texts()]
    assert labels == ["did not settle within the run", "left the envelope"]
    norm = ax.get_images()[0].norm
    assert (norm.vmin, norm.vmax) == (0.0, 4.0)  # 0 to the run's duration
    assert [t.get_text() for t in ax.get_xticklabels()] == ["0.2", "0.8"]
    assert to_rgba(ax.get_images()[0].cmap.get_bad()) == to_rgba(robustness.NEVER_COLOUR)


# ------------------------------------------------------------------ MAE bars
def test_error_bars_span_seeds_never_arm_lengths(tmp_path):
    # two seeds at each of two arm lengths, one summary (what combine_seeds writes)
    taus = [0.1, 0.3, 0.2, 0.6]
    arms = [0.2, 0.2, 1.0, 1.0]
    att = np.stack([_decay([-30, -20, -10], tau) for tau in taus])
    att[:, -40:, :] += np.array([1.0, 3.0, 2.0, 6.0])[:, None, None]  # steady-state offsets
    path = _save(tmp_path, "ppo", _traj("ppo", att, arms), seeds=[0, 1, 0, 1])
    mae = run_metric(read_summary(path / "summary.json"), "steady_state_mae_deg")
    fig = bars.mae_figure([path])
    panels = [ax for ax in fig.axes if ax.patches]
    assert len(panels) == 3  # one per axis, arm lengths side by side
    for axis, ax in enumerate(panels):
        heights = [p.get_height() for p in ax.patches]
        np.testing.assert_allclose(
            heights, [mae[:2, axis].mean(), mae[2:, axis].mean()], rtol=1e-12
        )
        (err,) = [c for c in ax.containers if hasattr(c, "errorbar") and c.errorbar]
        segs = err.errorbar.lines[2][0].get_segments()
        half = [abs(s[1, 1] - s[0, 1]) / 2 for s in segs]
        np.testing.assert_allclose(
            half, [mae[:2, axis].std(ddof=1), mae[2:, axis].std(ddof=1)], rtol=1e-9
        )
    assert [t.get_text() for t in panels[0].get_xticklabels()] == ["L=0.2", "L=1"]
    legend = panels[0].get_legend()
    assert (
        legend.get_title().get_text()
        == "bar: mean over seeds, error bar: +-1 sample std over seeds"
    )


def test_one_run_per_bar_has_no_error_bar(tmp_path):
    path = _save(tmp_path, "pd", _traj("pd", _decay([-30, -20, -10], 0.2)[None], [0.31]))
    fig = bars.mae_figure([path])
    (ax,) = [a for a in fig.axes if a.patches]
    assert [t.get_text() for t in ax.get_xticklabels()] == ["roll", "pitch", "yaw"]
    assert not any(getattr(c, "errorbar", None) for c in ax.containers)
    assert ax.get_legend().get_title().get_text() == "one run per bar (no error bar)"


def test_bars_are_means_not_medians_over_three_seeds(tmp_path):
    # three seeds whose steady-state errors are skewed (1, 2, 6 deg): mean 3 differs from
    # median 2, so a bar drawn from the median (or any other statistic) fails here
    offsets = np.array([1.0, 2.0, 6.0])
    att = np.stack([_decay([-30, -20, -10], 0.2) for _ in offsets])
    att[:, -40:, :] += offsets[:, None, None]
    path = _save(tmp_path, "ppo", _traj("ppo", att, [0.31] * 3), seeds=[0, 1, 2])
    mae = run_metric(read_summary(path / "summary.json"), "steady_state_mae_deg")
    assert not np.allclose(mae.mean(axis=0), np.median(mae, axis=0))
    fig = bars.mae_figure([path])
    (ax,) = [a for a in fig.axes if a.patches]
    np.testing.assert_allclose([p.get_height() for p in ax.patches], mae.mean(axis=0), rtol=1e-12)
