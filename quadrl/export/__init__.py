"""Export a trained policy as a deterministic controller: TorchScript, ONNX or a C header.

The controller maps physical inputs (attitude error in rad, rates in rad/s) to rotor
throttles: the env's observation scaling, the checkpoint's observation transforms, the
actor's mean, the SAS law when trained with one, and the clip to [0, 1] (``docs/spec.md``).
"""

from __future__ import annotations

from pathlib import Path

from quadrl.export.c_header import DEFAULT_PREFIX, check_prefix, header_text, write_c_header
from quadrl.export.pipeline import STAGE_CONVERTERS, ExportError, load_spec, spec_from_env
from quadrl.export.reference import ReferenceController
from quadrl.export.spec import Affine, Clip, ControllerSpec, History, Mlp, Sas
from quadrl.export.traced import write_onnx, write_torchscript

FORMATS = {"torchscript": ".pt", "onnx": ".onnx", "c": ".h"}
"""Export formats and the file suffix each writes."""


def export(
    spec: ControllerSpec, fmt: str, path: str | Path, c_prefix: str = DEFAULT_PREFIX
) -> Path:
    """Write ``spec`` in format ``fmt`` (one of :data:`FORMATS`) to ``path``; ``c_prefix``
    starts every name of a C header (:func:`~quadrl.export.c_header.check_prefix`)."""
    writers = {"torchscript": write_torchscript, "onnx": write_onnx}
    if fmt == "c":
        return write_c_header(spec, path, prefix=c_prefix)
    if fmt not in writers:
        raise ExportError(f"format={fmt!r} is invalid: expected one of {sorted(FORMATS)}")
    if c_prefix != DEFAULT_PREFIX:
        raise ExportError(f"c_prefix={c_prefix!r} applies to format=c only, not {fmt}")
    return writers[fmt](spec, path)


__all__ = [
    "FORMATS",
    "STAGE_CONVERTERS",
    "Affine",
    "Clip",
    "ControllerSpec",
    "ExportError",
    "History",
    "Mlp",
    "ReferenceController",
    "Sas",
    "check_prefix",
    "export",
    "header_text",
    "load_spec",
    "spec_from_env",
    "write_c_header",
    "write_onnx",
    "write_torchscript",
]
