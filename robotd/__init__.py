"""robotd: collision control for a two-wheel differential-drive robot."""

__version__ = "0.1.0"
