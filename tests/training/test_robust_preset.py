"""The ``env=robust`` preset: its ranges, and that it trains with every algo and sas."""

from __future__ import annotations

import pytest

from quadrl.dynamics.randomization import overlapping, parse_distribution
from quadrl.training.loop import train
from quadrl.training.run import prepare


def test_robust_preset_heldout_airframes_do_not_overlap_training(compose_cfg):
    cfg = compose_cfg("env=robust")
    typed, _, _ = prepare(cfg)
    train_d = parse_distribution(typed.env.distributions["train"])
    held = parse_distribution(typed.env.distributions["heldout"])
    assert typed.env.randomize == "train"
    assert overlapping(train_d, held) == []
    assert set(held) <= set(train_d)  # held out on fields that training varies
    # the paper's arm range lies inside training, the worst case (1.5 m) is held out
    assert train_d["arm_length"].low <= 0.1 and train_d["arm_length"].high >= 1.2
    assert held["arm_length"].low <= 1.5 <= held["arm_length"].high


@pytest.mark.parametrize(
    ("algo", "sas"), [("ppo", "none"), ("ppo_dwc_pd", "param_iii"), ("ppo_dwc", "param_i")]
)
# the third pair takes the sas= override that is not its algo's default
def test_robust_preset_trains_with_algo_and_sas(compose_cfg, tiny, tmp_path, algo, sas):
    cfg = compose_cfg(*tiny, "env=robust", f"algo={algo}", f"sas={sas}")
    typed, container, _ = prepare(cfg)
    result = train(typed, tmp_path, container, max_iterations=1)
    assert result.iterations == 1
    assert all(r["frames"] > 0 for r in result.history)


def test_unknown_distribution_name_is_a_config_error(compose_cfg):
    from quadrl.config import ConfigError

    cfg = compose_cfg("env=robust", "env.randomize=trian")
    with pytest.raises(ConfigError, match="env.randomize='trian' is invalid"):
        prepare(cfg)
