"""Test-session settings shared by the whole suite.

wandb must never touch the network or the disk from a test, and the unit tests run many
small tensor ops for which one torch thread is faster than several (and keeps timings
stable when other processes share the CPU).
"""

import os
import subprocess
import sys
from pathlib import Path

os.environ["WANDB_MODE"] = "disabled"

import pytest  # noqa: E402
import torch  # noqa: E402

torch.set_num_threads(1)


@pytest.fixture
def cuda_device() -> torch.device:
    """The CUDA device for ``@pytest.mark.gpu`` tests; skips where there is none."""
    if not torch.cuda.is_available():
        pytest.skip("no CUDA device")
    return torch.device("cuda")


ROOT = Path(__file__).resolve().parents[1]
HEAVY = ("torchrl", "scipy", "matplotlib")
_REFUSE = f"""
import runpy, sys
sys.argv = sys.argv[1:]
try:
    runpy.run_path(sys.argv[0], run_name="__main__")
except SystemExit as e:
    print("exit", e.code, *sorted(m for m in {HEAVY!r} if m in sys.modules))
"""


@pytest.fixture
def refusal():
    """``refusal(script, *args)`` runs ``scripts/<script>`` in a fresh interpreter and
    returns its exit status and which of :data:`HEAVY` it had imported by then."""

    def run(script: str, *args: str) -> tuple[int, list[str]]:
        env = {**os.environ, "WANDB_MODE": "disabled", "PYTHONPATH": str(ROOT)}
        proc = subprocess.run(
            [sys.executable, "-c", _REFUSE, str(ROOT / "scripts" / script), *args],
            capture_output=True,
            text=True,
            env=env,
            cwd=ROOT,
            timeout=120,
        )
        words = proc.stdout.split()
        assert words[:1] == ["exit"], proc.stdout + proc.stderr
        return int(words[1]), words[2:]

    return run
