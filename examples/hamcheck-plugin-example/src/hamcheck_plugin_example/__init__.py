"""Example hamcheck plugin: the ``linear-extrapolation`` generator."""

__version__ = "0.1.0"
