"""Figures from saved evaluation outputs and training CSV logs."""

from __future__ import annotations

import sys
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from omegaconf import OmegaConf

from quadrl import plotting
from quadrl.config import SasConfig, TrainConfig
from quadrl.controllers.laws import get_preset
from quadrl.evaluation.controllers import PDBaseline, PIDBaseline
from quadrl.evaluation.rollout import evaluate
from quadrl.evaluation.scenarios import SCENARIOS, ScenarioConfig

PNG = b"\x89PNG\r\n\x1a\n"


def _is_png(path: Path) -> bool:
    return path.is_file() and path.stat().st_size > 5_000 and path.read_bytes()[:8] == PNG


@pytest.fixture(scope="module")
def eval_dirs(tmp_path_factory) -> dict[str, Path]:
    """Saved outputs of PD-III, PD-I and PID on a short robustness grid and on tracking."""
    root = tmp_path_factory.mktemp("eval")
    grid = ScenarioConfig(
        name="grid",
        initial_attitude_deg=[[-10.0, -10.0, -10.0], [-30.0, -20.0, -10.0]],
        arm_length=[0.1, 0.5, 1.0],
        duration_s=3.0,
    )
    ctrls = {
        "pd3": PDBaseline(get_preset("param_iii"), "param_iii"),
        "pd1": PDBaseline(get_preset("param_i"), "param_i"),
        "pid": PIDBaseline(),
    }
    out = {}
    for name, ctrl in ctrls.items():
        evaluate(ctrl, grid).save(root / f"grid_{name}")
        evaluate(ctrl, replace(SCENARIOS["tracking"], duration_s=3.0)).save(root / f"track_{name}")
        out[f"grid_{name}"] = root / f"grid_{name}"
        out[f"track_{name}"] = root / f"track_{name}"
    return out


@pytest.fixture
def figures(monkeypatch) -> list:
    """Every matplotlib figure saved during the test, in order, for reading its artists."""
    from matplotlib.figure import Figure

    saved: list = []
    original = Figure.savefig

    def savefig(self, *args, **kwargs):
        saved.append(self)
        return original(self, *args, **kwargs)

    monkeypatch.setattr(Figure, "savefig", savefig)
    return saved


def _solid_lines(ax) -> list:
    return [ln for ln in ax.get_lines() if ln.get_linestyle() == "-" and len(ln.get_xdata()) > 1]


def test_each_response_panel_plots_that_axis_of_the_trajectories(eval_dirs, tmp_path, figures):
    from quadrl.results.io import Trajectories

    # run 1 marked as having left the envelope at 1 s: its line must end there
    t = Trajectories.load(eval_dirs["grid_pd1"] / "trajectories.npz")
    t.alive[1, 50:] = False
    t.save(tmp_path / "trajectories.npz")
    plotting.plot_attitude_responses([tmp_path / "trajectories.npz"], tmp_path / "r.png")
    (fig,) = figures
    # 3 arm lengths x 2 starts: one row per arm length (small multiples), each panel the
    # median of that airframe's two runs (over those still inside the envelope)
    arms = list(dict.fromkeys(t.arm_length.tolist()))
    panels = [ax for ax in fig.axes if ax.get_title()]
    assert len(panels) == 3 * len(arms) == 9
    for k, arm in enumerate(arms):
        runs = np.flatnonzero(t.arm_length == arm)
        assert len(runs) == 2
        for a in range(3):
            ax = panels[3 * k + a]
            assert f"L = {arm:g} m" in ax.get_title()
            (line,) = _solid_lines(ax)
            np.testing.assert_array_equal(line.get_xdata(), t.time)
            ys = np.where(t.alive[runs], t.attitude_deg[runs, :, a], np.nan)
            np.testing.assert_allclose(line.get_ydata(), np.nanmedian(ys, axis=0))
            band = ax.collections[0].get_paths()[0].vertices[:, 1]
            assert band.min() == pytest.approx(np.nanmin(ys))
            assert band.max() == pytest.approx(np.nanmax(ys))
            (target,) = [ln for ln in ax.get_lines() if ln.get_linestyle() == "--"]
            np.testing.assert_array_equal(target.get_ydata(), t.desired_deg[0, :, a])


@pytest.mark.parametrize("metric", ["steady_state_mae_deg", "iae_deg_s", "settling_time_s"])
def test_bars_are_the_summary_means_of_the_requested_metric(eval_dirs, tmp_path, figures, metric):
    # the grid has 6 conditions (3 arm lengths x 2 starts), one run each: one panel per
    # axis, one bar per condition and summary, height = mean of the finite values of that
    # condition's runs (0 where none is finite)
    from matplotlib.container import BarContainer

    from quadrl.results.io import read_summary, run_metric

    summaries = [read_summary(eval_dirs[k] / "summary.json") for k in ("grid_pd3", "grid_pd1")]
    plotting.plot_mae_bars(
        [eval_dirs[k] / "summary.json" for k in ("grid_pd3", "grid_pd1")],
        tmp_path / "mae.png",
        metric=metric,
    )
    conds = list(
        dict.fromkeys(
            (float(a), tuple(float(x) for x in st))
            for s in summaries
            for a, st in zip(
                run_metric(s, "arm_length"), run_metric(s, "initial_attitude_deg"), strict=True
            )
        )
    )
    assert len(conds) == 6
    panels = figures[0].axes
    assert len(panels) == 3
    for axis, ax in enumerate(panels):
        groups = [c for c in ax.containers if isinstance(c, BarContainer) and len(c) == 6]
        assert len(groups) == len(summaries)
        for bars, s in zip(groups, summaries, strict=True):
            v = run_metric(s, metric)[:, axis]
            arm, start = run_metric(s, "arm_length"), run_metric(s, "initial_attitude_deg")
            expected = []
            for a, st in conds:
                sel = (arm == a) & (start == np.array(st)).all(axis=1)
                fin = v[sel][np.isfinite(v[sel])]
                expected.append(fin.mean() if fin.size else 0.0)
            heights = [r.get_height() for r in bars]
            np.testing.assert_allclose(heights, expected, rtol=1e-12, err_msg=f"axis {axis}")


def test_error_vs_arm_length_plots_the_summed_iae_per_arm_length(eval_dirs, tmp_path, figures):
    from quadrl.results.io import read_summary, run_metric

    summaries = [eval_dirs[k] / "summary.json" for k in ("grid_pd3", "grid_pid")]
    plotting.plot_error_vs_arm_length(summaries, tmp_path / "arm.png")
    (ax,) = figures[0].axes
    lines = [ln for ln in ax.get_lines() if ln.get_marker() == "o"]
    assert len(lines) == 2
    for line, path in zip(lines, summaries, strict=True):
        s = read_summary(path)
        arm, total = run_metric(s, "arm_length"), run_metric(s, "iae_deg_s").sum(axis=1)
        np.testing.assert_array_equal(line.get_xdata(), [0.1, 0.5, 1.0])
        expected = [total[arm == a].mean() for a in (0.1, 0.5, 1.0)]
        np.testing.assert_allclose(line.get_ydata(), expected, rtol=1e-12)


def test_attitude_responses_from_npz(eval_dirs, tmp_path):
    files = [eval_dirs[k] / "trajectories.npz" for k in ("track_pd3", "track_pid", "grid_pd1")]
    out = plotting.plot_attitude_responses(files, tmp_path / "resp.png", title="Fig. 8")
    assert _is_png(out)
    # dirs work as well, and a subset of runs
    out2 = plotting.plot_attitude_responses(
        [eval_dirs["grid_pd3"]], tmp_path / "r2.png", runs=[0, 5]
    )
    assert _is_png(out2)


def test_mae_bars_and_error_vs_arm_length(eval_dirs, tmp_path):
    summaries = [eval_dirs[k] / "summary.json" for k in ("grid_pd3", "grid_pd1", "grid_pid")]
    assert _is_png(plotting.plot_mae_bars(summaries, tmp_path / "mae.png"))
    assert _is_png(plotting.plot_error_vs_arm_length(summaries, tmp_path / "arm.png"))
    assert _is_png(plotting.plot_robustness_map(summaries, tmp_path / "map.png"))


def test_plotting_does_not_import_torch():
    import subprocess

    code = (
        "import sys, quadrl.plotting, quadrl.results.io, quadrl.results.scoring; "
        "print('torch' in sys.modules)"
    )
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert res.stdout.strip() == "False"


def test_cli_writes_a_figure(eval_dirs, tmp_path):
    from quadrl.plotting.__main__ import main

    assert main(["arm", str(eval_dirs["grid_pd3"]), "-o", str(tmp_path / "c.png")]) == 0
    assert _is_png(tmp_path / "c.png")
    assert main(["mae", str(tmp_path / "missing"), "-o", str(tmp_path / "d.png")]) == 2


# ------------------------------------------------------------------ training curves
def _fake_run(root: Path, name: str, algo_loss: str, sas: str, seed: int, n: int = 120) -> Path:
    run = root / name
    scalars = run / "logs" / "train" / "scalars"
    scalars.mkdir(parents=True)
    steps = (np.arange(1, n + 1) * 4096).astype(int)
    rng = np.random.default_rng(seed)
    ret = -100 * np.exp(-np.arange(n) / 30) + rng.normal(0, 1, n)
    loss = 10 * np.exp(-np.arange(n) / 20) + seed
    for key, vals in (("return_mean", ret), ("loss_critic", loss)):
        (scalars / f"{key}.csv").write_text(
            "".join(f"{s},{v}\n" for s, v in zip(steps, vals, strict=True))
        )
    sas_cfg = (
        SasConfig()
        if sas == "none"
        else SasConfig(name=sas, k_p=list(get_preset(sas).k_p), k_d=list(get_preset(sas).k_d))
    )
    cfg = OmegaConf.structured(TrainConfig(sas=sas_cfg))
    cfg.algo.loss = algo_loss
    OmegaConf.save(cfg, run / "config.yaml")
    return run


def test_block_mean_of_groups():
    steps = np.arange(10, dtype=float)
    values = np.arange(10, dtype=float) * 2
    x, y = plotting.block_mean(steps, values, group=4)
    # blocks [0..3], [4..7], [8, 9]
    np.testing.assert_allclose(x, [1.5, 5.5, 8.5])
    np.testing.assert_allclose(y, [3.0, 11.0, 17.0])
    x1, y1 = plotting.block_mean(steps, values, group=1)
    np.testing.assert_array_equal(y1, values)


def test_read_scalars_keeps_last_value_of_a_repeated_step(tmp_path):
    d = tmp_path / "logs" / "train" / "scalars"
    d.mkdir(parents=True)
    (d / "fps.csv").write_text("1,10.0\n2,20.0\n2,25.0\n3,30.0\n")
    steps, vals = plotting.read_scalars(tmp_path, "fps")
    np.testing.assert_array_equal(steps, [1, 2, 3])
    np.testing.assert_array_equal(vals, [10.0, 25.0, 30.0])


def test_seed_average_of_irregular_logs(tmp_path):
    # return_mean is logged only when episodes end: runs log at different steps
    for i, rows in enumerate(["10,1.0\n30,3.0\n50,5.0\n", "20,2.0\n40,4.0\n60,6.0\n"]):
        d = tmp_path / f"r{i}" / "logs" / "train" / "scalars"
        d.mkdir(parents=True)
        (d / "return_mean.csv").write_text(rows)
    c = plotting.seed_average([tmp_path / "r0", tmp_path / "r1"], "return_mean", group=1)
    # common range [20, 50], grid = union of steps in it; both runs are y = step / 10 there
    np.testing.assert_array_equal(c.steps, [20, 30, 40, 50])
    np.testing.assert_allclose(c.mean, [2.0, 3.0, 4.0, 5.0])
    np.testing.assert_allclose(c.std, 0.0, atol=1e-12)


def test_seed_average_and_training_figure(tmp_path):
    sweep = tmp_path / "sweep"
    for seed in range(3):
        _fake_run(sweep, f"ppo_dwc_seed{seed}", "dwc", "none", seed)
        _fake_run(sweep, f"ppo_pd_seed{seed}", "clip", "param_iii", seed)
    runs = plotting.group_runs_by_variant([sweep])
    assert set(runs) == {"ppo_dwc", "ppo_pd-param_iii"}
    assert all(len(v) == 3 for v in runs.values())
    curve = plotting.seed_average(runs["ppo_dwc"], "loss_critic", group=50)
    # loss = 10 exp(-k/20) + seed: the seed mean adds 1, the std over seeds 0, 1, 2 is 1
    assert curve.n_seeds == 3 and len(curve.steps) == 3  # 120 points in blocks of 50
    first = 10 * np.exp(-np.arange(50) / 20).mean() + 1.0
    assert curve.mean[0] == pytest.approx(first)
    np.testing.assert_allclose(curve.std, 1.0)
    out = plotting.plot_training_curves(runs, tmp_path / "curves.png", group=10)
    assert _is_png(out)
