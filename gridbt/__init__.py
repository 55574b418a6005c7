"""gridbt: a behaviour-tree mission executive for camera-guided robots on taped floor grids."""

__version__ = "0.1.0"
