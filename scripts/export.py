"""Export a trained policy as a deterministic controller (``docs/spec.md``):

    python scripts/export.py checkpoint=outputs/RUN format=c
    python scripts/export.py checkpoint=outputs/RUN/checkpoint.pt format=onnx out=policy.onnx
    python scripts/export.py checkpoint=outputs/RUN format=torchscript verify=false

Writes the actor's mean with the checkpoint's observation normalisation, the SAS law when
trained with one and the clip to [0, 1], from physical inputs to rotor throttles; then
runs it as its users will (``torch.jit.load``, ``onnxruntime``, ``cc`` + ``ctypes``) and
prints the largest difference to the PyTorch controller. The file is written beside
``out`` and moved there once checked: a failed write or check leaves nothing at ``out``.
Config: ``ExportConfig``.
"""

from __future__ import annotations

import os
import shutil
import sys
import tempfile
from pathlib import Path

from hydra import compose, initialize_config_dir

from quadrl.config import ConfigError, check_override_types
from quadrl.export.config import ExportConfig, register_export_config, to_export_config

CONF_DIR = str(Path(__file__).resolve().parents[1] / "conf")


def main(argv: list[str]) -> int:
    register_export_config()
    try:
        check_override_types(argv, ExportConfig)  # verify=2 is not true
        with initialize_config_dir(config_dir=CONF_DIR, version_base="1.3"):
            cfg = to_export_config(compose("export_schema", overrides=argv))
    except Exception as err:  # Hydra's override errors span lines; keep the first
        print(f"error: {str(err).strip().splitlines()[0]}", file=sys.stderr)
        return 2
    from quadrl.checkpoint import resolve_checkpoint
    from quadrl.export import ExportError

    try:
        ckpt = resolve_checkpoint(cfg.checkpoint)  # type: ignore[arg-type]
        out = checked_out_path(cfg.out_path(ckpt), ckpt)
    except (ConfigError, FileNotFoundError, ValueError) as err:
        print(f"error: {err}", file=sys.stderr)
        return 2
    try:  # written and checked beside `out`, then moved there: never a partial file
        out.parent.mkdir(parents=True, exist_ok=True)
        tmp = Path(tempfile.mkdtemp(prefix=f".{out.name}.", dir=out.parent))
    except OSError as err:
        return _cannot_write(out, err)
    try:
        return _export(cfg, ckpt, out, tmp)
    except (ConfigError, ExportError, FileNotFoundError, ValueError) as err:
        print(f"error: {err}", file=sys.stderr)
        return 2
    except OSError as err:
        return _cannot_write(out, err)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)


def _export(cfg: ExportConfig, ckpt: Path, out: Path, tmp: Path) -> int:
    from quadrl.export import export, load_spec
    from quadrl.export.verify import find_cc, max_error

    spec = load_spec(ckpt)
    path = export(spec, cfg.format, tmp / out.name, c_prefix=cfg.c_prefix)
    kind = f"with history ({spec.state_dim} floats of memory)" if spec.stateful else "no memory"
    sas = "with SAS" if spec.sas is not None else "no SAS"
    print(f"{spec.meta['variant']} ({sas}, {kind}) -> {out}")
    if cfg.verify and cfg.format == "c" and find_cc() is None:
        print("not verified: no C compiler (cc, gcc or clang) on PATH")
    elif cfg.verify:
        err = max_error(spec, cfg.format, path, n=cfg.samples, c_prefix=cfg.c_prefix)
        print(f"max |throttle - PyTorch| over {cfg.samples} random inputs: {err:.2e}")
        if err > 1e-5:
            print(f"error: the export differs from PyTorch by more than 1e-5: {out} not written")
            return 1
    os.replace(path, out)
    return 0


def _cannot_write(out: Path, err: OSError) -> int:
    print(f"error: out={out}: cannot write there ({err.strerror})", file=sys.stderr)
    return 2


def checked_out_path(out: Path, checkpoint: Path) -> Path:
    """``out``, refused when it is a directory or the checkpoint being exported."""
    if out.is_dir():
        raise ValueError(f"out={out} is a directory: expected the file to write")
    if out.exists() and out.resolve() == checkpoint.resolve():
        raise ValueError(f"out={out} is the checkpoint being exported: choose another file")
    return out


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
