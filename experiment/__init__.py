"""Runtime for human-in-the-loop pedestrian–automated-vehicle crossing experiments."""

__version__ = "0.1.0"
