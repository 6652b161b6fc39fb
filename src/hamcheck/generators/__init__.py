"""Trajectory generators: the protocol in ``base`` and the built-in implementations."""
