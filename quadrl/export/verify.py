"""Run an export the way its users will (``torch.jit.load``, ``onnxruntime``, the C header
compiled with the system ``cc`` and called through ``ctypes``) and compare it with the
PyTorch reference."""

from __future__ import annotations

import ctypes
import shutil
import subprocess
import tempfile
import warnings
from pathlib import Path

import numpy as np
import torch

from quadrl.export.c_header import DEFAULT_PREFIX, check_prefix
from quadrl.export.reference import ReferenceController
from quadrl.export.spec import ControllerSpec

CFLAGS = ("-std=c99", "-Wall", "-Werror", "-pedantic")
"""What the C header must compile under (the issue's ``cc -std=c99 -Wall -Werror``)."""


def random_inputs(
    spec: ControllerSpec, n: int = 10_000, seed: int = 0, steps: int = 1
) -> tuple[np.ndarray, np.ndarray]:
    """``n`` (or ``(steps, n)``) random physical inputs across the envelope, float32:
    errors uniform in ``+-1.5 angle_limit`` (a target off level plus the envelope; a
    quarter of them within ``+-0.1 angle_limit``, where a trained controller works), rates
    uniform in ``+-rate_limit``."""
    al, rl = float(spec.meta["angle_limit_rad"]), float(spec.meta["rate_limit_rad_s"])
    rng = np.random.default_rng(seed)
    shape = (steps, n, 3)
    err = rng.uniform(-1.5 * al, 1.5 * al, shape)
    near = rng.random((steps, n, 1)) < 0.25
    err = np.where(near, err / 15.0, err)
    rates = rng.uniform(-rl, rl, shape)
    out = err.astype(np.float32), rates.astype(np.float32)
    return (out[0][0], out[1][0]) if steps == 1 else out


def reference_rollout(spec: ControllerSpec, err: np.ndarray, rates: np.ndarray) -> np.ndarray:
    """The reference on inputs ``(n, 3)`` (stateless) or ``(T, n, 3)`` sequences (stateful:
    state carried along the first axis from :meth:`initial_state`). Returns throttles."""
    ref = ReferenceController(spec).eval()
    with torch.no_grad():
        if not ref.stateful:
            return ref(torch.from_numpy(err), torch.from_numpy(rates)).numpy()
        state = ref.initial_state(err.shape[1])
        out = []
        for e, r in zip(err, rates, strict=True):
            u, state = ref(torch.from_numpy(e), torch.from_numpy(r), state)
            out.append(u.numpy())
        return np.stack(out)


def run_torchscript(path: str | Path, err: np.ndarray, rates: np.ndarray) -> np.ndarray:
    with warnings.catch_warnings():  # torch 2.13 marks torch.jit deprecated
        warnings.simplefilter("ignore", DeprecationWarning)
        module = torch.jit.load(str(path))
    with torch.no_grad():
        if err.ndim == 2:
            return module(torch.from_numpy(err), torch.from_numpy(rates)).numpy()
        state = module.state0.repeat(err.shape[1], 1)
        out = []
        for e, r in zip(err, rates, strict=True):
            u, state = module(torch.from_numpy(e), torch.from_numpy(r), state)
            out.append(u.numpy())
        return np.stack(out)


def run_onnx(
    path: str | Path, err: np.ndarray, rates: np.ndarray, initial_state: np.ndarray | None = None
) -> np.ndarray:
    import onnxruntime as ort

    sess = ort.InferenceSession(str(path), providers=["CPUExecutionProvider"])
    if err.ndim == 2:
        return sess.run(["throttle"], {"attitude_error_rad": err, "rates_rad_s": rates})[0]
    if initial_state is None:
        raise ValueError("a stateful ONNX controller needs its initial state")
    state, out = initial_state, []
    for e, r in zip(err, rates, strict=True):
        u, state = sess.run(
            ["throttle", "next_state"], {"attitude_error_rad": e, "rates_rad_s": r, "state": state}
        )
        out.append(u)
    return np.stack(out)


_WRAPPER = """#include "{header}"
/* batch entry points for ctypes; the header itself stays the per-call API */
{body}
"""
_STATELESS = """void quadrl_act_batch(int n, const float *e, const float *r, float *u) {
    int k;
    for (k = 0; k < n; ++k) quadrl_act(e + 3 * k, r + 3 * k, u + 4 * k);
}"""
_STATEFUL = """int quadrl_context_size(void) { return (int)sizeof(quadrl_context); }
void quadrl_init_batch(int n, quadrl_context *ctx) {
    int k;
    for (k = 0; k < n; ++k) quadrl_init(ctx + k);
}
void quadrl_step_batch(int n, quadrl_context *ctx, const float *e, const float *r, float *u) {
    int k;
    for (k = 0; k < n; ++k) quadrl_step(ctx + k, e + 3 * k, r + 3 * k, u + 4 * k);
}"""


def find_cc() -> str | None:
    """The system C compiler (``cc``, else ``gcc`` or ``clang``), or None."""
    return next((c for c in ("cc", "gcc", "clang") if shutil.which(c)), None)


class CController:
    """The C header compiled into a shared library with :data:`CFLAGS` and loaded with
    ``ctypes``; :meth:`act` (stateless) or :meth:`reset`/:meth:`step` (with history) on
    batches of ``(n, 3)`` float32 inputs."""

    def __init__(
        self,
        header: str | Path,
        stateful: bool,
        build_dir: str | Path | None = None,
        prefix: str = DEFAULT_PREFIX,
    ):
        check_prefix(prefix)
        cc = find_cc()
        if cc is None:
            raise RuntimeError("no C compiler (cc, gcc or clang) on PATH")
        header = Path(header).resolve()
        self._tmp = None if build_dir is not None else tempfile.TemporaryDirectory()
        out = Path(build_dir if build_dir is not None else self._tmp.name)  # type: ignore[union-attr]
        src = out / "quadrl_ctypes.c"
        body = (_STATEFUL if stateful else _STATELESS).replace("quadrl_", f"{prefix}_")
        src.write_text(_WRAPPER.format(header=header, body=body))
        lib = out / "libquadrl_ctypes.so"
        cmd = [cc, *CFLAGS, "-O2", "-shared", "-fPIC", str(src), "-o", str(lib), "-lm"]
        res = subprocess.run(cmd, capture_output=True, text=True)
        if res.returncode != 0:
            raise RuntimeError(f"{' '.join(cmd)} failed:\n{res.stderr}")
        self.lib = ctypes.CDLL(str(lib))
        self._prefix = prefix
        self.stateful = stateful
        self._ctx: ctypes.Array | None = None
        self._n = 0

    def _fn(self, name: str):
        return getattr(self.lib, f"{self._prefix}_{name}")

    @staticmethod
    def _f(a: np.ndarray):
        return np.ascontiguousarray(a, dtype=np.float32).ctypes.data_as(
            ctypes.POINTER(ctypes.c_float)
        )

    def act(self, err: np.ndarray, rates: np.ndarray) -> np.ndarray:
        n = err.shape[0]
        u = np.zeros((n, 4), np.float32)
        e, r = np.ascontiguousarray(err, np.float32), np.ascontiguousarray(rates, np.float32)
        self._fn("act_batch")(ctypes.c_int(n), self._f(e), self._f(r), self._f(u))
        return u

    def reset(self, n: int) -> None:
        size = self._fn("context_size")()
        self._ctx = (ctypes.c_char * (size * n))()
        self._n = n
        self._fn("init_batch")(ctypes.c_int(n), self._ctx)

    def step(self, err: np.ndarray, rates: np.ndarray) -> np.ndarray:
        if self._ctx is None or err.shape[0] != self._n:
            raise RuntimeError("call reset(n) first, with n = the batch size")
        u = np.zeros((self._n, 4), np.float32)
        e, r = np.ascontiguousarray(err, np.float32), np.ascontiguousarray(rates, np.float32)
        self._fn("step_batch")(ctypes.c_int(self._n), self._ctx, self._f(e), self._f(r), self._f(u))
        return u

    def rollout(self, err: np.ndarray, rates: np.ndarray) -> np.ndarray:
        """Like :func:`reference_rollout`."""
        if not self.stateful:
            return self.act(err, rates)
        self.reset(err.shape[1])
        return np.stack([self.step(e, r) for e, r in zip(err, rates, strict=True)])


def max_error(
    spec: ControllerSpec,
    fmt: str,
    path: str | Path,
    n: int = 10_000,
    c_prefix: str = DEFAULT_PREFIX,
) -> float:
    """Largest absolute throttle difference between the export at ``path`` and the
    reference on :func:`random_inputs` (sequences of 20 steps for a controller with
    history); ``c_prefix``: the names of a C header."""
    steps = 20 if spec.stateful else 1
    err, rates = random_inputs(spec, n if steps == 1 else max(1, n // steps), steps=steps)
    want = reference_rollout(spec, err, rates)
    if fmt == "torchscript":
        got = run_torchscript(path, err, rates)
    elif fmt == "onnx":
        init = None
        if spec.stateful:
            init = ReferenceController(spec).initial_state(err.shape[1]).numpy()
        got = run_onnx(path, err, rates, init)
    elif fmt == "c":
        got = CController(path, spec.stateful, prefix=c_prefix).rollout(err, rates)
    else:
        raise ValueError(f"unknown format {fmt!r}")
    return float(np.abs(got - want).max())
