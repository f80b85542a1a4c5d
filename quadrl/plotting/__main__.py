"""Figures from saved evaluation and training outputs.

Examples::

    python -m quadrl.plotting responses outputs/eval/A outputs/eval/B -o fig8.png
    python -m quadrl.plotting mae outputs/eval/A outputs/eval/B -o fig9.png
    python -m quadrl.plotting arm outputs/eval/pid outputs/eval/ppo -o fig11.png
    python -m quadrl.plotting map outputs/eval/pd outputs/eval/ppo -o map.png
    python -m quadrl.plotting training multirun/2026-01-01/12-00-00 -o fig6_7.png

Evaluation paths are eval output dirs (or their ``summary.json`` / ``trajectories.npz``);
training paths are run dirs or sweep dirs, grouped by the variant in their ``config.yaml``.
"""

from __future__ import annotations

import argparse
import errno
import sys
import tempfile
import zipfile
from pathlib import Path

from quadrl import plotting
from quadrl.cli import one_line
from quadrl.errors import IO_EXIT_CODE, DataError


def check_writable(out: Path) -> None:
    """Raise ``OSError`` now if the figure ``out`` could not be written, before any input is
    read or drawn: probes the nearest existing parent dir with a temporary file (``save``
    creates the missing ones)."""
    probe = out.parent.absolute()
    while not probe.exists() and probe != probe.parent:
        probe = probe.parent
    if not probe.is_dir():
        raise NotADirectoryError(errno.ENOTDIR, "cannot write the figure under a file", str(probe))
    try:
        with tempfile.TemporaryFile(dir=probe):
            pass
    except OSError as err:
        raise OSError(err.errno, f"cannot write the figure ({err.strerror})", str(out)) from None


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        prog="python -m quadrl.plotting",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    parser.add_argument("kind", choices=("responses", "mae", "arm", "map", "training"))
    parser.add_argument("paths", nargs="+", type=Path)
    parser.add_argument(
        "-o",
        "--out",
        type=Path,
        required=True,
        help="PNG file to write (a dir or a name without suffix: DIR/<kind>.png)",
    )
    parser.add_argument(
        "--group",
        type=int,
        default=1,
        help="training: means of blocks of this many log points (default 1: every point; "
        "the paper: 50)",
    )
    parser.add_argument(
        "--smooth",
        type=int,
        default=1,
        help="training: trailing mean over this many points (default 1: none)",
    )
    parser.add_argument(
        "--inset",
        choices=("auto", "on", "off"),
        default="auto",
        help="responses: zoomed inset of the transient (auto: when it is short)",
    )
    parser.add_argument(
        "--metrics",
        nargs="+",
        default=["loss_critic", "return_mean"],
        help="training: scalar names",
    )
    args = parser.parse_args(argv)
    if args.out.is_dir() or not args.out.suffix:
        args.out = args.out / f"{args.kind}.png"  # -o DIR: a file in it, not DIR.png
    try:
        check_writable(args.out)
    except OSError as err:
        print(f"error: {one_line(err)}", file=sys.stderr)
        return IO_EXIT_CODE
    try:
        if args.kind == "responses":
            inset = {"auto": None, "on": True, "off": False}[args.inset]
            out = plotting.plot_attitude_responses(args.paths, args.out, inset=inset)
        elif args.kind == "mae":
            out = plotting.plot_mae_bars(args.paths, args.out)
        elif args.kind == "arm":
            out = plotting.plot_error_vs_arm_length(args.paths, args.out)
        elif args.kind == "map":
            out = plotting.plot_robustness_map(args.paths, args.out)
        else:
            runs = plotting.group_runs_by_variant(args.paths)
            out = plotting.plot_training_curves(
                runs, args.out, args.metrics, args.group, smooth=args.smooth
            )
    except (OSError, ValueError, KeyError, EOFError, zipfile.BadZipFile) as err:
        # empty, truncated or garbled inputs: one line, never a traceback
        print(f"error: {one_line(err)}", file=sys.stderr)
        if isinstance(err, FileNotFoundError | KeyError):
            return 2  # a wrong path or name on the command line
        return IO_EXIT_CODE if isinstance(err, OSError) else DataError.exit_code
    print(out)
    return 0


if __name__ == "__main__":
    sys.exit(main())
