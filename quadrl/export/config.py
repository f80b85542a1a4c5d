"""Config of ``scripts/export.py`` (a Hydra structured config: a misspelt key is an error)."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from hydra.core.config_store import ConfigStore
from omegaconf import DictConfig, OmegaConf

from quadrl.config import ConfigError
from quadrl.schema import doc

FORMAT_SUFFIX = {"torchscript": ".pt", "onnx": ".onnx", "c": ".h"}


@dataclass
class ExportConfig:
    """What ``scripts/export.py`` writes and how it checks it."""

    checkpoint: str | None = doc(
        None, help="the training checkpoint: a checkpoint.pt or its run dir", valid="required"
    )
    format: str = doc("c", help="export format", valid="torchscript | onnx | c")
    out: str | None = doc(
        None, help="file to write; null: policy.<pt|onnx|h> in the checkpoint's run dir"
    )
    verify: bool = doc(
        True,
        help="run the export as its users will (torch.jit.load, onnxruntime, cc + ctypes) "
        "and compare it with the PyTorch controller; above 1e-5: exit 1, nothing written",
    )
    samples: int = doc(10_000, help="random physical inputs of the check", valid="int >= 1")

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
