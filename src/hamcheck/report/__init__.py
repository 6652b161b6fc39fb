"""Reports: the stdout table of an evaluation run (``table``), its figures (``figures``), its
self-contained ``report.html`` (``html``) and the training curves (``training_curve``);
:func:`save_figure` writes every image atomically.

Both work from the run's files alone (``metrics.csv``, ``results.json`` or ``config.json``,
``samples.npz``; ``latency.json`` in a folder of an earlier hamcheck, whose config did not
hold the latency JSON), so ``hamcheck report DIR`` rebuilds them
without recomputing anything. matplotlib is imported only by ``figures``, on standalone
``Figure`` objects: the backend is never changed.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from hamcheck.errors import missing_extra
from hamcheck.files import atomic_path


def figures_missing() -> str | None:
    """None where matplotlib imports; else what is missing and how to add it (``matplotlib,
    which is not installed: pip install 'hamcheck[figures]'``), for the one line of a
    command whose figures are a by-product: it leaves them out and does the rest."""
    try:
        import matplotlib  # noqa: F401
    except ImportError as exc:
        hint = missing_extra(exc)
        if hint is None:  # matplotlib is there but broken: its own error says why
            raise
        return hint
    return None


def save_figure(fig: Any, path: str | Path) -> Path:
    """``fig`` written atomically to ``path`` (its format from the name, as savefig's)."""
    with atomic_path(path, suffix=Path(path).suffix) as tmp:
        fig.savefig(tmp)
    return Path(path)
