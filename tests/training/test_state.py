"""TrainState's checkpoint layout: formats it reads and refuses, what a resume needs, and the
state of its parts (episode window, batch-reuse buffer). The exact-resume behaviour itself
is in test_resume.py."""

from __future__ import annotations

import pytest
import torch
from tensordict import TensorDict

from quadrl.checkpoint import CHECKPOINT_FORMAT, load_checkpoint
from quadrl.errors import CheckpointError
from quadrl.objectives import BatchReuseBuffer
from quadrl.training.episodes import EpisodeWindow
from quadrl.training.state import TrainState


def test_a_newer_checkpoint_format_is_refused_in_one_line(tmp_path):
    path = tmp_path / "checkpoint.pt"
    torch.save({"config": {}, "loss": {}, "format": CHECKPOINT_FORMAT + 1}, path)
    for read in (load_checkpoint, TrainState.load):
        with pytest.raises(CheckpointError, match=f"format {CHECKPOINT_FORMAT + 1}") as err:
            read(path)
        assert "\n" not in str(err.value)


def test_a_checkpoint_without_the_resume_state_names_what_it_lacks(tmp_path):
    # what load_policy needs (config, weights) but not a resume: the collector's carrier,
    # the env's state, the RNG streams
    payload = {
        "format": CHECKPOINT_FORMAT,
        "config": {},
        "loss": {},
        "actor": {},
        "optimizer": {},
        "iteration": 3,
        "frames": 1536,
        "episodes": {},
    }
    with pytest.raises(CheckpointError, match=r"cannot be resumed: it lacks \['carrier'"):
        TrainState.from_payload(payload, "ckpt.pt")
    with pytest.raises(CheckpointError, match=r"'env', 'torch_rng'\]"):
        TrainState.from_payload(payload, "ckpt.pt")


def test_episode_window_state_round_trip_and_mismatch():
    window = EpisodeWindow(4)
    batch = TensorDict(
        {
            "next": {
                "done": torch.tensor([[[False], [True], [True]], [[True], [False], [True]]]),
                "episode_reward": -torch.arange(6.0).reshape(2, 3, 1),
                "step_count": torch.arange(6).reshape(2, 3, 1),
                "terminated": torch.tensor(
                    [[[False], [True], [False]], [[True], [False], [False]]]
                ),
            }
        },
        batch_size=[2, 3],
    )
    assert window.add(batch) == 4
    copy = EpisodeWindow(4)
    copy.load_state_dict(window.state_dict())
    assert copy.stats() == window.stats()
    # time-major: step 0 of env 1, step 1 of env 0, step 2 of envs 0 and 1
    assert copy.returns.tolist() == [-3.0, -1.0, -2.0, -5.0]
    with pytest.raises(ValueError, match="differ in shape"):
        copy.load_state_dict({"returns": torch.zeros(2), "lengths": torch.zeros(3), "crashed": []})


def test_reuse_buffer_state_keeps_the_batches_and_refuses_more_than_capacity():
    buffer = BatchReuseBuffer(capacity=2)
    batches = [TensorDict({"x": torch.full((3,), float(i))}, batch_size=[3]) for i in range(2)]
    buffer.load_state_dict({"batches": batches})
    assert len(buffer) == 2
    assert [float(b["x"][0]) for b in buffer.state_dict()["batches"]] == [0.0, 1.0]
    with pytest.raises(ValueError, match="3 batches, more than capacity=2"):
        buffer.load_state_dict({"batches": [*batches, batches[0]]})
