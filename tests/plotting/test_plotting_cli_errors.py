"""``python -m quadrl.plotting``: bad inputs give one line, ``-o DIR`` writes into DIR."""

from __future__ import annotations

import json

import numpy as np

from quadrl.plotting.__main__ import main


def test_empty_or_truncated_inputs_give_one_line(tmp_path, capsys):
    empty = tmp_path / "trajectories.npz"
    empty.write_bytes(b"")
    assert main(["responses", str(empty), "-o", str(tmp_path / "a.png")]) == 6
    np.savez(tmp_path / "full.npz", x=np.zeros(1000))
    cut = tmp_path / "cut" / "trajectories.npz"
    cut.parent.mkdir()
    cut.write_bytes((tmp_path / "full.npz").read_bytes()[:100])
    assert main(["responses", str(cut), "-o", str(tmp_path / "b.png")]) == 6
    (tmp_path / "summary.json").write_text("")
    assert main(["mae", str(tmp_path / "summary.json"), "-o", str(tmp_path / "c.png")]) == 6
    (tmp_path / "s2.json").write_text(json.dumps({}))
    assert main(["mae", str(tmp_path / "s2.json"), "-o", str(tmp_path / "d.png")]) in (2, 6)
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 4 and all(line.startswith("error: ") for line in err), err
    assert not list(tmp_path.glob("*.png"))


def test_out_dir_gets_a_file_inside_not_dir_png(tmp_path):
    from dataclasses import replace

    from quadrl.controllers.laws import get_preset
    from quadrl.evaluation.controllers import PDBaseline
    from quadrl.evaluation.rollout import evaluate
    from quadrl.evaluation.scenarios import SCENARIOS

    tracking = replace(SCENARIOS["tracking"], duration_s=1.0)
    evaluate(PDBaseline(get_preset("param_iii"), "param_iii"), tracking).save(tmp_path / "pd")
    out = tmp_path / "figs"
    out.mkdir()
    assert main(["mae", str(tmp_path / "pd"), "-o", str(out)]) == 0
    assert (out / "mae.png").is_file() and not (tmp_path / "figs.png").exists()
