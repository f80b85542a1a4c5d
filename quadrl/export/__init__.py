"""Export a trained policy as a deterministic controller: TorchScript, ONNX or a C header.

The controller maps physical inputs (attitude error in rad, rates in rad/s) to rotor
throttles: the env's observation scaling, the checkpoint's observation transforms, the
actor's mean, the SAS law when trained with one, and the clip to [0, 1] (``docs/spec.md``).
"""

from __future__ import annotations

from pathlib import Path

from quadrl.export.c_header import header_text, write_c_header
from quadrl.export.pipeline import STAGE_CONVERTERS, ExportError, load_spec, spec_from_env
from quadrl.export.reference import ReferenceController
from quadrl.export.spec import Affine, Clip, ControllerSpec, History, Mlp, Sas
from quadrl.export.traced import write_onnx, write_torchscript

FORMATS = {"torchscript": ".pt", "onnx": ".onnx", "c": ".h"}
"""Export formats and the file suffix each writes."""


def export(spec: ControllerSpec, fmt: str, path: str | Path) -> Path:
    """Write ``spec`` in format ``fmt`` (one of :data:`FORMATS`) to ``path``."""
    writers = {"torchscript": write_torchscript, "onnx": write_onnx, "c": write_c_header}
    if fmt not in writers:
        raise ExportError(f"format={fmt!r} is invalid: expected one of {sorted(FORMATS)}")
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
    "export",
    "header_text",
    "load_spec",
    "spec_from_env",
    "write_c_header",
    "write_onnx",
    "write_torchscript",
]
