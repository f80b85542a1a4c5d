"""``benchmarks.train.goal_lines``: issue 8's training goals judged from the threshold rows."""

from __future__ import annotations

from benchmarks.train import PLAIN, SB3, goal_lines

FAST = "optim.lr=1e-3 algo.num_epochs=2"


def row(wall: float | None, fps: float = 50_000.0) -> dict:
    return {"wall": wall, "fps": fps}


def test_the_best_peer_sets_the_bar_and_frames_per_second_are_judged_at_the_defaults():
    rows = {
        "ppo": row(4.4, fps=60_000.0),
        PLAIN: row(4.0, fps=50_000.0),
        SB3: row(4.2),
        f"ppo {FAST}": row(1.0),
        f"{PLAIN} {FAST}": row(1.1),
    }
    lines = goal_lines(rows)
    assert len(lines) == 3
    defaults, fps, fast = lines
    # 4.4 s against plain torch's 4.0 s (the faster peer), not SB3's 4.2 s
    assert "4.40 s against the best peer's 4.00 s (plain torch): 1.10x, missed" in defaults
    assert "1.10x plain torch, 1.05x SB3" in defaults
    assert "60.0 k against plain torch's 50.0 k: 1.20x, met" in fps
    assert f"`ppo` at `{FAST}`" in fast and "0.91x, met" in fast


def test_a_peer_that_never_reached_the_threshold_does_not_set_the_bar():
    lines = goal_lines({"ppo": row(4.0), PLAIN: row(None, fps=60_000.0), SB3: row(5.0)})
    assert "4.00 s against the best peer's 5.00 s (SB3): 0.80x, met" in lines[0]
    assert "0.83x, missed (>= 1.00x)" in lines[1]  # frames/s still against plain torch
    assert "met: no peer reached" in goal_lines({"ppo": row(4.0), SB3: row(None)})[0]


def test_quadrl_missing_the_threshold_misses_the_goal():
    (line,) = goal_lines({"ppo": row(None), SB3: row(5.0)})
    assert "missed: quadrl reached the threshold on no seed" in line


def test_only_ppo_settings_that_a_peer_also_ran_are_judged():
    rows = {"ppo_dwc": row(1.0), f"ppo {FAST}": row(1.0), "ppo": row(2.0), PLAIN: row(2.0)}
    lines = goal_lines(rows)
    assert len(lines) == 2 and all("at the defaults" in line for line in lines)
    assert "1.00x, met" in lines[0]  # equal to the best peer meets "at most"
