"""The names of the study's evaluation runs and the files they leave, written once.

:mod:`hamcheck.study.reproduce` runs one ``hamcheck eval`` per name of :data:`EVAL_RUNS`
into ``OUT/ARM/eval/NAME``, and :mod:`hamcheck.study.runs` reads those folders back
through :func:`eval_dir`, which refuses a name the study does not run: a renamed run is an
error, not a table of "–".
"""

from __future__ import annotations

from pathlib import Path

DPF_GRADIENT = "dpf-gradient"
DPF_GRADIENT_PRACTICAL = "dpf-gradient-practical"
DPF_SNIS = "dpf-snis"
TRANSFORMER_GRADIENT = "transformer-gradient"
TRANSFORMER_SNIS = "transformer-snis"
DPF_GRADIENT_PRACTICAL_LAG = "dpf-gradient-practical-lag"
DPF_SNIS_LAG = "dpf-snis-lag"
DPF_GRADIENT_LAG = "dpf-gradient-lag"
TRANSFORMER_GRADIENT_LAG = "transformer-gradient-lag"
TRANSFORMER_SNIS_LAG = "transformer-snis-lag"
DPF_SNIS_LAG_MOMENTUM = "dpf-snis-lag-momentum"
TRANSFORMER_SNIS_LAG_MOMENTUM = "transformer-snis-lag-momentum"
DPF_SNIS_SWEEP_LAG = "dpf-snis-sweep-lag"
DPF_SNIS_SWEEP = "dpf-snis-sweep"

#: Every evaluation run of the study, in the order ``hamcheck reproduce`` runs them.
EVAL_RUNS = (
    DPF_GRADIENT, DPF_GRADIENT_PRACTICAL, DPF_SNIS, TRANSFORMER_GRADIENT, TRANSFORMER_SNIS,
    DPF_GRADIENT_PRACTICAL_LAG, DPF_SNIS_LAG, DPF_GRADIENT_LAG,
    TRANSFORMER_GRADIENT_LAG, TRANSFORMER_SNIS_LAG, DPF_SNIS_LAG_MOMENTUM,
    TRANSFORMER_SNIS_LAG_MOMENTUM, DPF_SNIS_SWEEP_LAG, DPF_SNIS_SWEEP,
)  # fmt: skip
#: What ``hamcheck bench latency --json`` prints, kept in each arm's folder.
LATENCY_FILE = "latency.json"
#: The folder of ``hamcheck bench frontier --out`` in each arm's folder, and its record.
FRONTIER_DIR = "frontier"
FRONTIER_FILE = "frontier.json"


#: The folder of ``hamcheck bench guidance-map --out`` in each arm's folder (the DPF's; another
#: generator's has its name appended), and its record.
GUIDANCE_MAP_DIR = "guidance-map"
#: The generators whose guidance map results.md shows where the study folder holds one, in page
#: order (the study's own stage makes the DPF's).
GUIDANCE_MAP_GENERATORS = ("dpf", "transformer")
GUIDANCE_MAP_FILE = "guidance-map.json"


class UnknownStage(LookupError):
    """A name that is not one of the study's runs: the study and its write-up disagree."""


def check_run(name: str) -> str:
    """``name``, if the study runs an evaluation of that name; else :class:`UnknownStage`."""
    if name not in EVAL_RUNS:
        raise UnknownStage(
            f"the study runs no evaluation called {name!r}; its runs: {', '.join(EVAL_RUNS)}"
        )
    return name


def eval_dir(out: Path, arm: str, name: str) -> Path:
    """The folder of the study's evaluation run ``name`` for ``arm``."""
    return Path(out) / arm / "eval" / check_run(name)


def latency_path(out: Path, arm: str) -> Path:
    """The latency benchmark's output for ``arm``."""
    return Path(out) / arm / LATENCY_FILE


def frontier_dir(out: Path, arm: str) -> Path:
    """The quality-cost frontier's folder for ``arm``."""
    return Path(out) / arm / FRONTIER_DIR


def guidance_map_name(generator: str = "dpf") -> str:
    """The folder name of ``generator``'s guidance map."""
    return GUIDANCE_MAP_DIR if generator == "dpf" else f"{GUIDANCE_MAP_DIR}-{generator}"


def guidance_map_dir(out: Path, arm: str, generator: str = "dpf") -> Path:
    """The folder of ``generator``'s guidance map for ``arm``."""
    return Path(out) / arm / guidance_map_name(generator)
