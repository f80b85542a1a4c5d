"""TorchRL environments."""

from quadrl.envs.attitude import QuadrotorAttitudeEnv

__all__ = ["QuadrotorAttitudeEnv"]
