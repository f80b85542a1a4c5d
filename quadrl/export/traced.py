"""TorchScript and ONNX exports of :class:`~quadrl.export.reference.ReferenceController`."""

from __future__ import annotations

import json
import warnings
from pathlib import Path

import torch

from quadrl.export.reference import ReferenceController
from quadrl.export.spec import ControllerSpec

INPUTS = ("attitude_error_rad", "rates_rad_s")
OUTPUTS = ("throttle",)
STATE_IN, STATE_OUT = "state", "next_state"


def _example(ref: ReferenceController, batch: int = 2) -> tuple[torch.Tensor, ...]:
    g = torch.Generator().manual_seed(0)
    args: tuple[torch.Tensor, ...] = (
        torch.rand(batch, 3, generator=g) - 0.5,
        torch.rand(batch, 3, generator=g) - 0.5,
    )
    if ref.stateful:
        args = (*args, ref.initial_state(batch))
    return args


def metadata(spec: ControllerSpec) -> dict[str, str]:
    """Provenance and interface written into every export (all values as strings)."""
    meta = {k: str(v) for k, v in spec.meta.items()}
    meta["inputs"] = ", ".join(INPUTS + ((STATE_IN,) if spec.stateful else ()))
    meta["outputs"] = ", ".join(OUTPUTS + ((STATE_OUT,) if spec.stateful else ()))
    meta["state_size"] = str(1 + spec.state_dim if spec.stateful else 0)
    if spec.stateful:  # the state after a reset: a started flag, then the padding
        meta["initial_state"] = json.dumps(ReferenceController(spec).state0.flatten().tolist())
    meta["spec"] = "docs/spec.md"
    return meta


def write_torchscript(spec: ControllerSpec, path: str | Path) -> Path:
    """A traced module (``torch.jit.load`` it): ``(error (B,3), rates (B,3)[, state]) ->
    throttle (B,4)[, next_state]``; ``quadrl.json`` in its extra files holds
    :func:`metadata`."""
    ref = ReferenceController(spec).eval()
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    with torch.no_grad(), warnings.catch_warnings():
        # torch 2.13 marks torch.jit deprecated; TorchScript is still what C++ (libtorch)
        # deployments load, and torch.jit.load reads it
        warnings.simplefilter("ignore", DeprecationWarning)
        traced = torch.jit.trace(ref, _example(ref), check_trace=True)
        extra = {"quadrl.json": json.dumps(metadata(spec))}
        torch.jit.save(traced, str(path), _extra_files=extra)
    return path


def write_onnx(spec: ControllerSpec, path: str | Path, opset: int = 17) -> Path:
    """An ONNX model with a dynamic batch axis, inputs ``attitude_error_rad``,
    ``rates_rad_s`` (and ``state``), outputs ``throttle`` (and ``next_state``), and
    :func:`metadata` in its ``metadata_props``; checked with ``onnx.checker``."""
    import onnx

    ref = ReferenceController(spec).eval()
    names_in = list(INPUTS) + ([STATE_IN] if ref.stateful else [])
    names_out = list(OUTPUTS) + ([STATE_OUT] if ref.stateful else [])
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    with torch.no_grad(), warnings.catch_warnings():
        # the TorchScript-based exporter: the torch.export one needs onnxscript, and
        # this graph (a few matmuls) is the same either way
        warnings.simplefilter("ignore", DeprecationWarning)
        torch.onnx.export(
            ref,
            _example(ref),
            str(path),
            dynamo=False,
            input_names=names_in,
            output_names=names_out,
            dynamic_axes={n: {0: "batch"} for n in names_in + names_out},
            opset_version=opset,
        )
    model = onnx.load(str(path))
    for k, v in metadata(spec).items():
        model.metadata_props.append(onnx.StringStringEntryProto(key=k, value=v))
    onnx.checker.check_model(model)
    onnx.save(model, str(path))
    return path
