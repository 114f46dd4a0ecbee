"""hilloc: guaranteed (set-membership) robot localization with infrastructure sensors."""

__version__ = "0.1.0"
