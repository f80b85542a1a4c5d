"""Test-session settings shared by the whole suite.

wandb must never touch the network or the disk from a test, and the unit tests run many
small tensor ops for which one torch thread is faster than several (and keeps timings
stable when other processes share the CPU).
"""

import os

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
