"""torch modules (HNN, diffusion backbones) and the project-wide checkpoint format.

Importing this package imports nothing heavy; its modules import torch themselves.
"""
