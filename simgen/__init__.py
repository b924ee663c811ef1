"""simgen: multi-drone harbour datasets on MuJoCo (RGB, depth, segmentation, poses)."""

__version__ = "0.2.0"
