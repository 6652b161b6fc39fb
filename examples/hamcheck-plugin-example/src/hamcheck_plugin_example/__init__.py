"""Example hamcheck plugin: the ``quadratic-extrapolation`` generator."""

__version__ = "0.2.0"
