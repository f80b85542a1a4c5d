"""Exports: the reference equals the training pipeline, every format matches the reference
on 10 000 inputs, the C header's constraints, the ctypes closed loop, the script."""

from __future__ import annotations

import importlib.util
import re
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import torch

from quadrl import keys
from quadrl.envs.factory import make_base_env
from quadrl.evaluation.scenarios import get_scenario
from quadrl.export import ReferenceController, export, load_spec
from quadrl.export.verify import (
    CFLAGS,
    CController,
    find_cc,
    random_inputs,
    reference_rollout,
    run_onnx,
    run_torchscript,
)
from quadrl.policies import load_policy

ROOT = Path(__file__).resolve().parents[2]
needs_cc = pytest.mark.skipif(find_cc() is None, reason="no C compiler (cc, gcc, clang) on PATH")
TOL = 1e-5


def pipeline_rollout(ckpt: Path, n: int = 512, steps: int = 12):
    """The trained policy in its training env (actor mean, SAS transform, env clip): the
    states it saw and the throttles the env applied."""
    loaded = load_policy(ckpt)
    env = loaded.make_env(n, init_rate_range_deg=200.0, init_attitude_range_deg=44.0)
    env.set_seed(3)
    with torch.no_grad():
        td = env.rollout(steps, loaded.policy, break_when_any_done=False)
    err = (td[keys.ATTITUDE] - td[keys.DESIRED_ATTITUDE]).reshape(-1, 3)
    return err, td[keys.RATES].reshape(-1, 3), td["next", keys.APPLIED_ACTION].reshape(-1, 4)


@pytest.mark.parametrize("which", ["ckpt_sas", "ckpt_bare", "ckpt_trained"])
def test_reference_equals_policy_plus_transform(which, request):
    ckpt = request.getfixturevalue(which)
    spec = load_spec(ckpt)
    assert (spec.sas is not None) == (which != "ckpt_bare")
    err, rates, applied = pipeline_rollout(ckpt)
    with torch.no_grad():
        got = ReferenceController(spec)(err, rates)
    torch.testing.assert_close(got, applied, atol=1e-6, rtol=0)
    # not trivially saturated: most throttles lie strictly inside (0, 1)
    assert ((applied > 0) & (applied < 1)).float().mean() > 0.5
    if spec.sas is not None and which == "ckpt_sas":
        # the policy's residual matters: dropping it changes the throttle
        no_policy = ReferenceController(spec)
        no_policy.half_width.zero_()
        no_policy.center.zero_()
        assert (no_policy(err, rates) - applied).abs().max() > 0.1


@pytest.mark.parametrize("fmt", ["torchscript", "onnx", pytest.param("c", marks=needs_cc)])
@pytest.mark.parametrize("which", ["ckpt_sas", "ckpt_bare"])
def test_every_format_matches_reference_on_10k_inputs(fmt, which, request, tmp_path):
    spec = load_spec(request.getfixturevalue(which))
    path = export(spec, fmt, tmp_path / {"torchscript": "p.pt", "onnx": "p.onnx", "c": "p.h"}[fmt])
    err, rates = random_inputs(spec, 10_000, seed=1)
    want = reference_rollout(spec, err, rates)
    if fmt == "torchscript":
        got = run_torchscript(path, err, rates)
        module = torch.jit.load(str(path))  # used as is, it gives plain tensors
        assert not module(torch.from_numpy(err[:2]), torch.from_numpy(rates[:2])).requires_grad
    elif fmt == "onnx":
        got = run_onnx(path, err, rates)
    else:
        got = CController(path, stateful=False).act(err, rates)
    assert got.shape == (10_000, 4) and got.dtype == np.float32
    np.testing.assert_allclose(got, want, atol=TOL, rtol=0)
    assert ((want > 0) & (want < 1)).mean() > 0.3  # the comparison is not all clip
    # the inputs span the envelope
    al = spec.meta["angle_limit_rad"]
    assert np.abs(err).max() > al and np.abs(rates).max() > 0.95 * spec.meta["rate_limit_rad_s"]


@needs_cc
def test_c_header_is_plain_c99(ckpt_sas, tmp_path):
    header = export(load_spec(ckpt_sas), "c", tmp_path / "quadrl_policy.h")
    text = header.read_text()
    assert re.findall(r"#include\s*(\S+)", text) == ["<math.h>"]
    assert not re.search(r"\b(malloc|calloc|realloc|free|printf|static float)\b", text)
    assert "static const float quadrl_n0_l0_w[384]" in text  # 64 x 6 weights
    assert "void quadrl_act(const float attitude_error_rad[3], const float rates_rad_s[3], " in text
    cc = find_cc()
    assert cc is not None
    # a unit that only includes it (nothing used) and one that calls it
    (tmp_path / "only.c").write_text('#include "quadrl_policy.h"\n')
    (tmp_path / "use.c").write_text(
        '#include "quadrl_policy.h"\nint main(void) {\n'
        "    float e[3] = {0.1f, -0.2f, 0.3f}, r[3] = {1.0f, 0.0f, -1.0f}, u[4];\n"
        "    quadrl_act(e, r, u);\n    return (u[0] >= 0.0f && u[0] <= 1.0f) ? 0 : 1;\n}\n"
    )
    for src, extra in (("only.c", ["-c", "-Wextra"]), ("use.c", ["-lm"])):
        res = subprocess.run(
            [cc, *CFLAGS, str(tmp_path / src), "-o", str(tmp_path / (src + ".out")), *extra],
            capture_output=True,
            text=True,
            cwd=tmp_path,
        )
        assert res.returncode == 0, res.stderr
    assert subprocess.run([str(tmp_path / "use.c.out")]).returncode == 0


@needs_cc
@pytest.mark.parametrize("name", ["policy.h", "2nd-policy.h"])
def test_c_header_guard_is_a_valid_macro(name, ckpt_bare, tmp_path):
    """The include guard comes from the file name: valid C whatever the name starts with,
    included twice in one unit."""
    header = export(load_spec(ckpt_bare), "c", tmp_path / name)
    (tmp_path / "twice.c").write_text(f'#include "{name}"\n#include "{name}"\n')
    cc = find_cc()
    assert cc is not None
    res = subprocess.run(
        [cc, *CFLAGS, "-Wextra", "-c", "twice.c", "-o", "twice.o"],
        capture_output=True,
        text=True,
        cwd=tmp_path,
    )
    assert res.returncode == 0, res.stderr
    # prefixed: a project's own policy.h (POLICY_H) does not hide this one
    guard = re.search(r"#ifndef (\S+)", header.read_text()).group(1)  # type: ignore[union-attr]
    assert guard.startswith("QUADRL_") and guard.endswith("_H")


@needs_cc
def test_two_prefixed_headers_link_into_one_program(ckpt_sas, ckpt_bare, tmp_path):
    """``c_prefix`` renames every name of the header (functions, arrays, macros, guard), so
    two controllers compile side by side (C99 and C++); each still gives its reference's
    throttles through its own names."""
    a = export(load_spec(ckpt_sas), "c", tmp_path / "policy.h", c_prefix="rollctl")
    export(load_spec(ckpt_bare), "c", tmp_path / "policy_b.h")  # the default prefix
    text = a.read_text()
    code = text[text.index("#ifndef") :]
    assert not re.search(r"\bquadrl_|\bQUADRL_", code), "a name kept the default prefix"
    assert "#ifndef ROLLCTL_POLICY_H" in code and "#define ROLLCTL_ANGLE_LIMIT_RAD" in code
    assert "static inline void rollctl_act(" in code
    main = (
        '#include "policy.h"\n#include "policy_b.h"\nint main(void) {\n'
        "    float e[3] = {0.1f, -0.2f, 0.3f}, r[3] = {1.0f, 0.0f, -1.0f}, u[4], v[4];\n"
        "    rollctl_act(e, r, u);\n    quadrl_act(e, r, v);\n"
        "    return (ROLLCTL_RATE_LIMIT_RAD_S > 0.0f && u[0] != v[0]) ? 0 : 1;\n}\n"
    )
    (tmp_path / "two.c").write_text(main)
    cc = find_cc()
    assert cc is not None
    builds = {"two": [cc, *CFLAGS, "-Wextra", "two.c", "-o", "two", "-lm"]}
    if shutil.which("g++"):  # and from C++ (the names are static: no extern "C" needed)
        (tmp_path / "two.cpp").write_text(main)
        builds["two_cpp"] = ["g++", "-Wall", "-Wextra", "-Werror", "two.cpp", "-o", "two_cpp"]
    for exe, cmd in builds.items():
        res = subprocess.run(cmd, capture_output=True, text=True, cwd=tmp_path)
        assert res.returncode == 0, (cmd, res.stderr)
        assert subprocess.run([str(tmp_path / exe)]).returncode == 0, exe
    err, rates = random_inputs(load_spec(ckpt_sas), 2000)
    got = CController(a, stateful=False, prefix="rollctl").act(err, rates)
    want = reference_rollout(load_spec(ckpt_sas), err, rates)
    assert np.abs(got - want).max() <= TOL
    with pytest.raises(RuntimeError, match="quadrl_act"):  # the default names are not there
        CController(a, stateful=False)


@needs_cc
def test_a_checkpoint_path_with_a_comment_end_still_compiles(ckpt_bare, tmp_path):
    spec = load_spec(ckpt_bare)
    spec.meta["checkpoint"] = "/runs/a*/b/checkpoint.pt"  # "*/" would end the comment
    header = export(spec, "c", tmp_path / "p.h")
    assert "/runs/a* /b/checkpoint.pt" in header.read_text()
    (tmp_path / "u.c").write_text('#include "p.h"\n')
    cc = find_cc()
    assert cc is not None
    res = subprocess.run(
        [cc, *CFLAGS, "-c", "u.c", "-o", "u.o"], capture_output=True, text=True, cwd=tmp_path
    )
    assert res.returncode == 0, res.stderr


@needs_cc
@pytest.mark.parametrize("which", ["ckpt_sas", "ckpt_trained"])
def test_c_closed_loop_reproduces_pytorch_tracking_rollout(which, request, tmp_path):
    """The C controller, fed the Python dynamics' state through ctypes, flies the paper's
    tracking scenario (Fig. 8) like the PyTorch policy in its training env (policies that
    stay in the envelope: a chaotic loop would amplify float rounding, whatever the
    export)."""
    ckpt = request.getfixturevalue(which)
    sc = get_scenario("tracking")
    loaded = load_policy(ckpt)
    steps = round(sc.duration_s / loaded.config.env.params.dt)
    start = torch.tensor(sc.initial_attitude_deg)
    env = loaded.make_env(1, initial_attitude_deg=start, episode_length_s=sc.duration_s)
    with torch.no_grad():
        ref = env.rollout(steps, loaded.policy, break_when_any_done=False)
    assert not ref["next", "terminated"].any()
    ctrl = CController(export(load_spec(ckpt), "c", tmp_path / "p.h"), stateful=False)
    base = make_base_env(
        loaded.config.env, num_envs=1, initial_attitude_deg=start, episode_length_s=sc.duration_s
    )
    td = base.reset()
    attitude, throttle = [], []
    for _ in range(steps):
        err = (td[keys.ATTITUDE] - td[keys.DESIRED_ATTITUDE]).numpy()
        u = ctrl.act(err, td[keys.RATES].numpy())
        td["action"] = torch.from_numpy(u)
        td = base.step(td)["next"].exclude("reward")
        attitude.append(td[keys.ATTITUDE].clone())
        throttle.append(torch.from_numpy(u))
    got = torch.stack(attitude, 1)
    want = ref["next", keys.ATTITUDE]
    assert got.shape == want.shape == (1, steps, 3)
    torch.testing.assert_close(got, want, atol=1e-5, rtol=0)
    torch.testing.assert_close(
        torch.stack(throttle, 1), ref["next", keys.APPLIED_ACTION], atol=1e-5, rtol=0
    )
    assert (want[0, 0] - want[0, -1]).abs().max() > 0.05  # the loop actually moved


def _script():
    spec = importlib.util.spec_from_file_location("export_script", ROOT / "scripts/export.py")
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    sys.modules["export_script"] = module
    spec.loader.exec_module(module)
    return module


@pytest.mark.parametrize("fmt", ["torchscript", "onnx", pytest.param("c", marks=needs_cc)])
def test_script_writes_and_verifies(fmt, ckpt_trained, capsys):
    rc = _script().main([f"checkpoint={ckpt_trained.parent}", f"format={fmt}", "samples=2000"])
    out = capsys.readouterr().out
    assert rc == 0, out
    suffix = {"torchscript": ".pt", "onnx": ".onnx", "c": ".h"}[fmt]
    assert (ckpt_trained.parent / f"policy{suffix}").is_file()
    err = float(re.search(r"random inputs: (\S+)", out).group(1))  # type: ignore[union-attr]
    assert err <= TOL


@pytest.mark.parametrize(
    ("args", "match"),
    [
        ([], "checkpoint is required"),
        (["checkpoint=/no/such/run"], "checkpoint not found: /no/such/run"),
        (["checkpoint=X", "format=tflite"], "format='tflite'"),
        (["checkpoint=X", "fromat=c"], "fromat"),
        (["checkpoint=X", "samples=0"], "samples=0"),
        (["checkpoint=X", "verify=2"], "verify=2 is invalid: verify takes true or false"),
        (["checkpoint=X", "c_prefix=_ctl"], "c_prefix='_ctl' is invalid: expected a C identifier"),
        (["checkpoint=X", "c_prefix=2ctl"], "c_prefix='2ctl' is invalid"),
        (["checkpoint=X", "c_prefix='my ctl'"], "c_prefix='my ctl' is invalid"),
        (["checkpoint=X", "format=onnx", "c_prefix=ctl"], "c_prefix='ctl' applies to format=c"),
    ],
)
def test_script_bad_input_is_one_line(args, match, capsys):
    assert _script().main(args) == 2
    err = capsys.readouterr().err.strip()
    assert match in err and "\n" not in err, err


@pytest.mark.parametrize(
    ("out", "match"),
    [
        ("{run}/checkpoint.pt", "is the checkpoint being exported"),
        ("{run}", "is a directory"),
        ("{run}/checkpoint.pt/p.h", "cannot write there"),
    ],
    ids=["the-checkpoint", "a-directory", "under-a-file"],
)
def test_script_bad_out_is_one_line_and_writes_nothing(out, match, ckpt_bare, capsys):
    run = ckpt_bare.parent
    before = {p.name: p.read_bytes() for p in run.iterdir()}
    args = [f"checkpoint={run}", f"out={out.format(run=run)}", "verify=false"]
    assert _script().main(args) == 2
    err = capsys.readouterr().err.strip()
    assert match in err and "\n" not in err, err
    assert {p.name: p.read_bytes() for p in run.iterdir()} == before  # nothing written


def test_script_leaves_no_file_when_the_check_fails(ckpt_bare, tmp_path, monkeypatch, capsys):
    import quadrl.export.verify as verify

    monkeypatch.setattr(verify, "max_error", lambda *a, **k: 1.0)
    out = tmp_path / "p.h"
    assert _script().main([f"checkpoint={ckpt_bare}", f"out={out}", "samples=10"]) == 1
    assert "not written" in capsys.readouterr().out
    assert list(tmp_path.iterdir()) == []  # neither the header nor its temporary copy
