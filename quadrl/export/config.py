"""Config of ``scripts/export.py`` (a Hydra structured config: a misspelt key is an error)."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from hydra.core.config_store import ConfigStore
from omegaconf import DictConfig, OmegaConf

from quadrl.config import ConfigError
from quadrl.export.c_header import DEFAULT_PREFIX, check_prefix
from quadrl.schema import doc

FORMAT_SUFFIX = {"torchscript": ".pt", "onnx": ".onnx", "c": ".h"}


@dataclass
class ExportConfig:
    """What ``scripts/export.py`` writes and how it checks it."""

    checkpoint: str | None = doc(
        None,
        help="the training checkpoint: a checkpoint.pt or its run dir",
        valid="required",
        source="docs/spec.md",
    )
    format: str = doc(
        "c", help="export format", valid="torchscript | onnx | c", source="docs/spec.md"
    )
    out: str | None = doc(
        None,
        help="file to write; null: policy.<pt|onnx|h> in the checkpoint's run dir",
        valid="a file path (not a directory, not the checkpoint)",
        source="quadrl",
    )
    verify: bool = doc(
        True,
        help="run the export as its users will (torch.jit.load, onnxruntime, cc + ctypes) "
        "and compare it with the PyTorch controller; above 1e-5: exit 1, nothing written",
        valid="bool",
        source="quadrl",
    )
    samples: int = doc(
        10_000, help="random physical inputs of the check", valid="int >= 1", source="quadrl"
    )
    c_prefix: str = doc(
        DEFAULT_PREFIX,
        help="format=c: the prefix of every name the header defines (quadrl_act, "
        "quadrl_context... and the QUADRL_ macros, in capitals), so that two exported "
        "controllers can be compiled into one program",
        valid="a C identifier starting with a letter; the default with other formats",
        source="quadrl",
    )

    def __post_init__(self) -> None:
        if self.checkpoint is None:
            raise ConfigError(
                "checkpoint is required: checkpoint=PATH (a checkpoint.pt or run dir)"
            )
        if self.format not in FORMAT_SUFFIX:
            raise ConfigError(
                f"format={self.format!r} is invalid: expected one of {sorted(FORMAT_SUFFIX)}"
            )
        if isinstance(self.samples, bool) or not isinstance(self.samples, int) or self.samples < 1:
            raise ConfigError(f"samples={self.samples!r} is invalid: expected an int >= 1")
        try:
            check_prefix(self.c_prefix)
        except ValueError as err:
            raise ConfigError(str(err)) from None
        if self.format != "c" and self.c_prefix != DEFAULT_PREFIX:
            raise ConfigError(
                f"c_prefix={self.c_prefix!r} applies to format=c only, not format={self.format}"
            )

    def out_path(self, checkpoint_file: Path) -> Path:
        if self.out is not None:
            return Path(self.out)
        return checkpoint_file.parent / f"policy{FORMAT_SUFFIX[self.format]}"


def register_export_config() -> None:
    ConfigStore.instance().store(name="export_schema", node=ExportConfig)


def to_export_config(cfg: DictConfig) -> ExportConfig:
    try:
        obj = OmegaConf.to_object(cfg)
    except ConfigError:
        raise
    except Exception as err:
        raise ConfigError(str(err).splitlines()[0]) from None
    assert isinstance(obj, ExportConfig)
    return obj
