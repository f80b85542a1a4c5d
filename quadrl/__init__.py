"""quadrl: TorchRL research framework for learning quadrotor attitude control."""

__version__ = "0.1.0"
