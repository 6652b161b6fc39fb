"""``--device`` checking: one clear :class:`InputError` before any work, not torch's traceback
halfway through a run (torch only notices a missing GPU when the first tensor moves there)."""

from __future__ import annotations

from hamcheck.errors import InputError

NAMES = "cpu, cuda, cuda:N or mps"


def available_devices() -> list[str]:
    """The device names this torch can use here: cpu, then cuda:0..., then mps."""
    import torch

    names = ["cpu"]
    if torch.cuda.is_available():
        names += [f"cuda:{i}" for i in range(torch.cuda.device_count())]
    if torch.backends.mps.is_available():
        names.append("mps")
    return names


def _why_not(dev) -> str | None:
    """Why ``dev`` (a torch.device) cannot be used here, after "is"; None if it can."""
    import torch

    if dev.type == "cpu":
        return None
    if dev.type == "cuda":
        if not torch.cuda.is_available():
            built = torch.version.cuda or getattr(torch.version, "hip", None)
            return "not available: " + (
                "no CUDA GPU is visible" if built else "this torch has no CUDA"
            )
        count = torch.cuda.device_count()
        if dev.index is not None and dev.index >= count:
            return f"not available: this machine has {count} CUDA GPU{'s' if count != 1 else ''}"
        return None
    if dev.type == "mps":
        if not torch.backends.mps.is_available():
            built = torch.backends.mps.is_built()
            return "not available: " + ("no MPS device here" if built else "this torch has no MPS")
        return None if dev.index in (None, 0) else "not available: the one MPS device is mps:0"
    return f"not a device hamcheck runs on ({NAMES})"


def check_device(name: str) -> str:
    """Return ``name`` if torch can run on it here; otherwise an InputError naming what can."""
    import torch

    try:
        dev = torch.device(name)
    except (RuntimeError, TypeError):
        reason = f"not a device name ({NAMES})"
    else:
        reason = _why_not(dev)
        if reason is None:
            return name
    shown = name or repr(name)
    raise InputError(f"--device {shown} is {reason}; available: {', '.join(available_devices())}")
