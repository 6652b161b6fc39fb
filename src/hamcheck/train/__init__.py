"""Training loops and presets (tiny / cpu / paper). Modules import torch themselves."""
