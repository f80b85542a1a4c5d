"""Export a trained policy as a deterministic controller (``docs/spec.md``):

    python scripts/export.py checkpoint=outputs/RUN format=c
    python scripts/export.py checkpoint=outputs/RUN/checkpoint.pt format=onnx out=policy.onnx
    python scripts/export.py checkpoint=outputs/RUN format=torchscript verify=false

Writes the actor's mean with the checkpoint's observation normalisation, the SAS law when
trained with one and the clip to [0, 1], from physical inputs to rotor throttles; then
runs it as its users will (``torch.jit.load``, ``onnxruntime``, ``cc`` + ``ctypes``) and
prints the largest difference to the PyTorch controller. Config: ``ExportConfig``.
"""

from __future__ import annotations

import sys
from pathlib import Path

from hydra import compose, initialize_config_dir

from quadrl.config import ConfigError
from quadrl.export.config import register_export_config, to_export_config

CONF_DIR = str(Path(__file__).resolve().parents[1] / "conf")


def main(argv: list[str]) -> int:
    register_export_config()
    try:
        with initialize_config_dir(config_dir=CONF_DIR, version_base="1.3"):
            cfg = to_export_config(compose("export_schema", overrides=argv))
    except Exception as err:  # Hydra's override errors span lines; keep the first
        print(f"error: {str(err).strip().splitlines()[0]}", file=sys.stderr)
        return 2
    from quadrl.checkpoint import resolve_checkpoint
    from quadrl.export import ExportError, export, load_spec
    from quadrl.export.verify import find_cc, max_error

    try:
        ckpt = resolve_checkpoint(cfg.checkpoint)  # type: ignore[arg-type]
        spec = load_spec(ckpt)
    except (ConfigError, ExportError, FileNotFoundError, ValueError) as err:
        print(f"error: {err}", file=sys.stderr)
        return 2
    path = export(spec, cfg.format, cfg.out_path(ckpt))
    kind = f"with history ({spec.state_dim} floats of memory)" if spec.stateful else "no memory"
    sas = "with SAS" if spec.sas is not None else "no SAS"
    print(f"{spec.meta['variant']} ({sas}, {kind}) -> {path}")
    if cfg.verify:
        if cfg.format == "c" and find_cc() is None:
            print("not verified: no C compiler (cc, gcc or clang) on PATH")
            return 0
        err = max_error(spec, cfg.format, path, n=cfg.samples)
        print(f"max |throttle - PyTorch| over {cfg.samples} random inputs: {err:.2e}")
        if err > 1e-5:
            print("error: the export differs from the PyTorch controller by more than 1e-5")
            return 1
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
