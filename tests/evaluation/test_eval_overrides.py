"""``scripts/eval.py``'s work in process: explicit overrides applied or refused, never
ignored; the output dir owned like a run dir; the real culprit named."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from hydra import compose, initialize_config_dir

from quadrl.apps.evaluate import evaluate_into
from quadrl.errors import ConfigError, RunDirError
from quadrl.evaluation.config import eval_label, register_eval_configs, to_eval_config

CONF = str(Path(__file__).resolve().parents[2] / "conf")


def _cfg(*overrides: str, hydra: bool = False):
    register_eval_configs()
    with initialize_config_dir(config_dir=CONF, version_base="1.3"):
        return compose("eval", overrides=list(overrides), return_hydra_config=hydra)


def test_env_override_of_a_checkpoint_is_applied_and_recorded(checkpoint_pd, tmp_path):
    args = [f"checkpoint={checkpoint_pd}", "env.params.arm_length=0.8", "plot=false"]
    evaluate_into(_cfg(*args), tmp_path, args)
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert summary["airframe"]["arm_length"] == 0.8  # was: the training airframe, 0.31
    assert summary["runs"][0]["arm_length"] == 0.8
    assert summary["env_overrides"] == {"params.arm_length": 0.8}
    assert summary["overrides"] == args
    with pytest.raises(RunDirError, match="already holds an evaluation"):
        evaluate_into(_cfg(*args), tmp_path, args)


def test_sas_override_with_a_policy_is_refused_before_any_file(checkpoint_pd, tmp_path):
    args = [f"checkpoint={checkpoint_pd}", "sas=param_i"]
    with pytest.raises(ConfigError, match="sas= applies to controller=pd"):
        evaluate_into(_cfg(*args), tmp_path / "out", args)
    assert not (tmp_path / "out").exists()


@pytest.mark.parametrize(
    ("override", "key"),
    [
        ("env.params.dt=-0.02", "env.params.dt"),  # was blamed on the steady-state window
        ("scenario.initial_attitude_deg=[]", "scenario.initial_attitude_deg"),  # was: traceback
        ("+metrics.band=1", "did you mean metrics.band_deg"),
        ("device=cuda:x", "device"),
    ],
)
def test_eval_names_the_real_culprit(override, key):
    with pytest.raises(ConfigError, match=key.replace(".", r"\.")):
        to_eval_config(_cfg("controller=pd", override))


def test_eval_dir_names_the_checkpoint_variant_and_the_sas(checkpoint_pd, tmp_path):
    run = tmp_path / "run"
    run.mkdir()
    (run / "config.yaml").write_text("seed: 4\nalgo: {loss: clip}\nsas: {name: param_ii}\n")
    assert eval_label("policy", "param_iii", str(run)) == "ppo_pd-param_ii_seed4"
    assert eval_label("pd", "param_i", None) == "pd-param_i"
    d = str(_cfg("controller=pd", "sas=param_ii", "scenario=stability", hydra=True).hydra.run.dir)
    assert d.endswith("_stability_pd-param_ii")
