"""The one batched path through the metric catalog, with its one warning policy.

``hamcheck score`` and the eval pipeline's per-call metrics both compute their columns with
:func:`metrics_in_batches`: ``batch_size`` trajectories at a time (the intermediate arrays'
memory stays bounded; the numbers do not depend on the size), and every warning a batch raises
is kept as a note that names the batch's trajectories, never printed by Python. Two kinds are
not notes: a degenerate reference (NMSE's NaN) and an undefined normalisation (a forced
trajectory's energy drift), whose only news is the NaN the values carry already.
"""

from __future__ import annotations

import warnings
from collections.abc import Callable
from typing import Any

import numpy as np

from hamcheck.metrics.accuracy import DegenerateReferenceWarning
from hamcheck.metrics.catalog import MetricInputs, compute
from hamcheck.metrics.energy import UndefinedNormalisationWarning

#: Trajectories scored at a time: bounds the memory of the intermediate arrays.
BATCH_SIZE = 1024
#: Warnings that say no more than a NaN in the values: not notes.
SAID_BY_NAN = (DegenerateReferenceWarning, UndefinedNormalisationWarning)


def metrics_in_batches(
    n: int,
    inputs_of: Callable[[np.ndarray], MetricInputs],
    scope: str,
    *,
    batch_size: int = BATCH_SIZE,
    progress: bool = False,
) -> tuple[dict[str, np.ndarray], list[str]]:
    """(values, notes): the catalog's ``scope`` columns of ``n`` trajectories ({name: [n]
    float64}, in column order) and one note per warning a batch raised, in order.

    ``inputs_of(idx)`` gives the :class:`~hamcheck.metrics.catalog.MetricInputs` of the
    trajectories ``idx`` (an index array); its own warnings are notes too. ``progress``: a
    tqdm bar on stderr, in trajectories. A note reads ``trajectories 0..1023: Category:
    message``.
    """
    size = max(1, int(batch_size))
    parts: dict[str, list[np.ndarray]] = {}
    notes: list[str] = []
    bar = _bar(n) if progress else None
    try:
        for lo in range(0, max(n, 1), size):
            idx = np.arange(lo, min(n, lo + size))
            with warnings.catch_warnings(record=True) as caught:
                warnings.simplefilter("always")
                values = compute(inputs_of(idx), scope)
            notes += [_note(w, idx) for w in caught if not issubclass(w.category, SAID_BY_NAN)]
            for name, v in values.items():
                parts.setdefault(name, []).append(v)
            if bar is not None:
                bar.update(idx.size)
    finally:
        if bar is not None:
            bar.close()
    return {name: np.concatenate(v) for name, v in parts.items()}, notes


def _note(caught: warnings.WarningMessage, idx: np.ndarray) -> str:
    where = f"trajectories {idx[0]}..{idx[-1]}" if idx.size else "no trajectories"
    return f"{where}: {caught.category.__name__}: {caught.message}"


def _bar(total: int) -> Any:
    from tqdm.auto import tqdm

    return tqdm(total=total, desc="score", unit="traj", dynamic_ncols=True)
