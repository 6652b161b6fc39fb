"""The metrics catalog: every per-trajectory column hamcheck writes, with its metadata.

A :class:`Metric` is a name, the :class:`Column` s it fills (CSV name, short label, units,
raw or robust HamRes, direction, where it is computed, whether ``hamcheck eval``'s table shows
it) and a ``compute`` that fills them for one batch from :class:`MetricInputs`. ``hamcheck
score``, ``hamcheck eval`` and the report all read their column lists from here, so a metric
registered as a plugin (entry-point group ``hamcheck.metrics``, an object that is a
``Metric``) shows up in all three::

    from hamcheck.metrics.catalog import MetricInputs, columns_for, compute

    inputs = MetricInputs(pred, reference, oracle=pinocchio_h, hamiltonian=hnn_h,
                          scale_q=sigma_q, scale_p=sigma_p)
    values = compute(inputs, "eval")  # {column name: [N] float64}, every eval column in order
    [c.name for c in columns_for("score")]

The built-in metrics are defined here; ``hamcheck.registry.BUILTIN_METRICS`` names them, in
report order, and :data:`BUILTIN` is that list (docs/metrics.md has the table of their
columns, which a test keeps equal to this catalog). Each is callable as its functional form
(``RMSE(pred, ref)`` is :func:`hamcheck.metrics.rmse`), so
``registry.get("metrics", "rmse")(pred, ref)`` is the plain function.

numpy only at import, like the rest of :mod:`hamcheck.metrics`; plugin metrics are imported
on the first call that lists columns.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np

from hamcheck.errors import InputError, PluginError, RegistryError
from hamcheck.metrics.accuracy import nmse, rmse
from hamcheck.metrics.authors import authors
from hamcheck.metrics.energy import energy_drift, power_residual
from hamcheck.metrics.residuals import ROBUST, hamres, hamres_robust

#: Where a column is computed: ``hamcheck score`` (and :func:`hamcheck.scoring.score`) and
#: ``hamcheck eval``'s metrics.csv.
SCOPES = ("score", "eval")
#: Units of eq. 18's raw HamRes: ‖r_q‖² plus ‖r_p‖², each in its own physical units.
RAW_HAMRES_UNITS = "rad²/s² + N²·m²"


# --- metadata -------------------------------------------------------------------------------


@dataclass(frozen=True)
class Column:
    """One per-trajectory column of a metric.

    ``name`` is the CSV column; ``label`` the short label of tables ("RMSE_q"); ``units``
    its units ("1": dimensionless); ``robust`` True for a robust HamRes, False for a raw
    one, None for anything else; ``scopes`` where it is computed ("score", "eval"); ``table``
    whether ``hamcheck eval``'s stdout table shows it.
    """

    name: str
    label: str
    units: str
    robust: bool | None = None
    lower_is_better: bool = True
    description: str = ""
    scopes: frozenset[str] = frozenset(SCOPES)
    table: bool = False

    def __post_init__(self) -> None:
        scopes = frozenset([self.scopes] if isinstance(self.scopes, str) else self.scopes)
        object.__setattr__(self, "scopes", scopes)
        for key in ("name", "label", "units"):
            value = getattr(self, key)
            if not isinstance(value, str) or not value.strip():
                raise InputError(f"metric column {self.name!r}: {key} must be a non-empty string")
        if not self.name.isidentifier():
            raise InputError(
                f"metric column name {self.name!r} must be an identifier (a-z, 0-9, _)"
            )
        if not scopes or not scopes <= set(SCOPES):
            raise InputError(
                f"metric column {self.name!r}: scopes must be some of {SCOPES}, "
                f"got {sorted(scopes)}"
            )
        if self.robust not in (True, False, None):
            raise InputError(f"metric column {self.name!r}: robust must be True, False or None")


@dataclass
class MetricInputs:
    """What a metric sees for one batch of N trajectories.

    ``pred`` and ``reference``: :class:`~hamcheck.Trajectories` of the same shape (the
    reference is MuJoCo's). ``oracle``: the Pinocchio Hamiltonian (numpy protocol).
    ``hamiltonian``: the Hamiltonian being judged (``hamcheck score``: the chosen one,
    Pinocchio by default; ``hamcheck eval``: the HNN), None when there is none, which makes
    its columns NaN. ``scale_q``/``scale_p``: the robust-HamRes scales σ_q, σ_p (also the
    authors' HamRes'); ``robust``: the robust-HamRes settings (smooth_sigma, delta, floor).
    """

    pred: Any
    reference: Any
    oracle: Any
    hamiltonian: Any = None
    scale_q: Any = None
    scale_p: Any = None
    robust: Mapping[str, float] = field(default_factory=lambda: dict(ROBUST))
    _shared: dict[Any, Any] = field(default_factory=dict, init=False, repr=False, compare=False)

    @property
    def n(self) -> int:
        return int(np.shape(self.pred.q)[0])

    def select(self, index: Any) -> MetricInputs:
        """The same inputs for a subset of the trajectories (``Trajectories.select``)."""
        return replace(self, pred=self.pred.select(index), reference=self.reference.select(index))

    def shared(self, key: Any, make: Callable[[], Any]) -> Any:
        """``make()``, computed once per inputs and ``key``: metrics share work through it."""
        if key not in self._shared:
            self._shared[key] = make()
        return self._shared[key]

    def nan(self) -> np.ndarray:
        return np.full(self.n, np.nan)

    def raw_hamres(self, hamiltonian: Any) -> np.ndarray:
        """Eq. 18's HamRes of ``pred`` under ``hamiltonian`` (computed once per Hamiltonian)."""
        return self.shared(("hamres", id(hamiltonian)), lambda: hamres(self.pred, hamiltonian))

    def robust_hamres(self, hamiltonian: Any) -> np.ndarray:
        """Robust HamRes of ``pred`` under ``hamiltonian`` with these scales and settings."""
        return self.shared(
            ("hamres_robust", id(hamiltonian)),
            lambda: hamres_robust(
                self.pred, hamiltonian, scale_q=self.scale_q, scale_p=self.scale_p, **self.robust
            ),
        )


class Metric:
    """A metric: its name, the :class:`Column` s it fills, and how.

    ``compute(inputs)`` is the function given: ``MetricInputs -> {column name: [N] values}``
    for every column of the metric (checked: each an [N] float64 array). ``function`` is
    the metric's functional form (``hamcheck.metrics.rmse`` for ``rmse``), which calling
    the Metric forwards to; a Metric without one is not callable.
    """

    def __init__(
        self,
        name: str,
        columns: Iterable[Column],
        compute: Callable[[MetricInputs], Mapping[str, Any]],
        *,
        function: Callable[..., Any] | None = None,
    ):
        self.name = name
        self.columns = tuple(columns)
        self._compute = compute
        self.function = function
        if not self.columns or not all(isinstance(c, Column) for c in self.columns):
            raise InputError(f"metric {name!r}: columns must be one or more Column objects")
        if self.function is not None:
            self.__doc__ = getattr(self.function, "__doc__", None)

    def __repr__(self) -> str:
        return f"Metric({self.name!r}, columns={[c.name for c in self.columns]})"

    def __call__(self, *args: Any, **kwargs: Any) -> Any:
        if self.function is None:
            raise TypeError(f"metric {self.name!r} has no functional form; use .compute(inputs)")
        return self.function(*args, **kwargs)

    def in_scope(self, scope: str) -> bool:
        return any(scope in c.scopes for c in self.columns)

    def compute(self, inputs: MetricInputs) -> dict[str, np.ndarray]:
        """Every column of this metric for the batch: {name: [N] float64}. A plugin metric's
        own exception (anything but :class:`InputError`) is one :class:`PluginError` line
        naming it; a built-in's passes unchanged."""
        try:
            values = self._compute(inputs)
        except InputError:
            raise
        except Exception as exc:
            if any(self is m for m in BUILTIN):
                raise
            text = " ".join(str(exc).split()) or "(no message)"
            raise PluginError(
                f"{_describe_plugin(self)} failed in compute(): {type(exc).__name__}: {text}"
            ) from exc
        if not isinstance(values, Mapping):
            raise InputError(f"metric {self.name!r} returned {type(values).__name__}, not a dict")
        out = {}
        for c in self.columns:
            if c.name not in values:
                raise InputError(f"metric {self.name!r} did not return its column {c.name!r}")
            v = np.asarray(values[c.name], dtype=np.float64)
            if v.shape != (inputs.n,):
                raise InputError(
                    f"metric {self.name!r} returned shape {v.shape} for column {c.name!r}; "
                    f"expected ({inputs.n},), one value per trajectory"
                )
            out[c.name] = v
        return out


def _describe_plugin(metric: Metric) -> str:
    """``metric 'peak-q' (plugin from my-pkg==0.1)``: the registry's name and origin of the
    plugin ``metric``."""
    from hamcheck import registry

    for entry in registry.metrics.entries():
        if entry.origin == registry.BUILTIN or entry.problem is not None:
            continue
        if registry.metrics.get(entry.name) is metric:
            return f"metric {entry.name!r} (plugin from {entry.origin})"
    return f"metric {metric.name!r} (a plugin)"


# --- the built-in metrics -------------------------------------------------------------------


def _rmse(x: MetricInputs) -> dict[str, np.ndarray]:
    e = rmse(x.pred, x.reference)
    return {"rmse_q": e["q"], "rmse_p": e["p"]}


def _nmse(x: MetricInputs) -> dict[str, np.ndarray]:
    e = nmse(x.pred, x.reference)
    return {"nmse_q": e["q"], "nmse_p": e["p"]}


def _judged(x: MetricInputs, how: Callable[[Any], np.ndarray]) -> np.ndarray:
    return x.nan() if x.hamiltonian is None else how(x.hamiltonian)


def _authors(x: MetricInputs) -> dict[str, np.ndarray]:
    return authors(x.pred, x.reference, x.hamiltonian, scale_q=x.scale_q, scale_p=x.scale_p)


_EVAL = frozenset({"eval"})

RMSE = Metric(
    "rmse",
    (
        Column("rmse_q", "RMSE_q", "rad", table=True,
               description="RMSE of q against the MuJoCo reference, mean over joints"),
        Column("rmse_p", "RMSE_p", "kg·m²/s", table=True,
               description="RMSE of p against the MuJoCo reference, mean over joints"),
    ),
    _rmse,
    function=rmse,
)  # fmt: skip
NMSE = Metric(
    "nmse",
    (
        Column("nmse_q", "NMSE_q", "1", table=True,
               description="MSE of q over the reference's Var_t, mean over used joints"),
        Column("nmse_p", "NMSE_p", "1",
               description="MSE of p over the reference's Var_t, mean over used joints"),
    ),
    _nmse,
    function=nmse,
)  # fmt: skip
HAMRES = Metric(
    "hamres",
    (
        Column("hamres", "HamRes_raw(HNN)", RAW_HAMRES_UNITS, robust=False,
               description="raw HamRes (eq. 18) under the judged Hamiltonian: score's "
               "--hamiltonian, eval's HNN (NaN without one)"),
    ),
    lambda x: {"hamres": _judged(x, x.raw_hamres)},
    function=hamres,
)  # fmt: skip
HAMRES_ROBUST = Metric(
    "hamres-robust",
    (
        Column("hamres_robust", "HamRes(HNN)", "1", robust=True, table=True,
               description="robust HamRes (Appendix C) under the judged Hamiltonian: score's "
               "--hamiltonian, eval's HNN (NaN without one)"),
    ),
    lambda x: {"hamres_robust": _judged(x, x.robust_hamres)},
    function=hamres_robust,
)  # fmt: skip
HAMRES_ORACLE = Metric(
    "hamres-oracle",
    (
        Column("hamres_oracle_robust", "HamRes(oracle)", "1", robust=True, table=True,
               description="robust HamRes (Appendix C) under the Pinocchio oracle, with the "
               "same scales as hamres_robust"),
    ),
    lambda x: {"hamres_oracle_robust": x.robust_hamres(x.oracle)},
    function=hamres_robust,
)  # fmt: skip
HAMRES_ORACLE_RAW = Metric(
    "hamres-oracle-raw",
    (
        Column("hamres_oracle_raw", "HamRes_raw(oracle)", RAW_HAMRES_UNITS, robust=False,
               scopes=_EVAL, description="raw HamRes (eq. 18) under the Pinocchio oracle"),
    ),
    lambda x: {"hamres_oracle_raw": x.raw_hamres(x.oracle)},
    function=hamres,
)  # fmt: skip
POWER_RESIDUAL = Metric(
    "power-residual",
    (
        Column("power_residual", "PowerRes(oracle)", "1",
               description="work-energy balance dH/dt vs q̇·τ under the Pinocchio oracle, "
               "relative"),
    ),
    lambda x: {"power_residual": power_residual(x.pred, x.oracle)},
    function=power_residual,
)  # fmt: skip
ENERGY_DRIFT = Metric(
    "energy-drift",
    (
        Column("energy_drift", "Drift(oracle)", "1",
               description="max_t |H_t - H_0| / |H_0| under the Pinocchio oracle; NaN for "
               "forced trajectories"),
    ),
    lambda x: {"energy_drift": energy_drift(x.pred, x.oracle)},
    function=energy_drift,
)  # fmt: skip
AUTHORS = Metric(
    "authors",
    (
        Column("nmse_q_authors", "NMSE_q, authors'", "1", scopes=_EVAL,
               description="the paper authors' NMSE of q: over Var_t of the generated "
               "trajectory"),
        Column("nmse_p_authors", "NMSE_p, authors'", "1", scopes=_EVAL,
               description="the paper authors' NMSE of p: over Var_t of the generated "
               "trajectory"),
        Column("hamres_authors", "HamRes, authors'", "1", robust=False, scopes=_EVAL,
               description="the paper authors' HamRes: eq. 18's residuals over σ², a mean, "
               "under the judged Hamiltonian (NaN without one)"),
    ),
    _authors,
    function=authors,
)  # fmt: skip


def _builtin_metrics() -> tuple[Metric, ...]:
    """The Metrics that ``registry.BUILTIN_METRICS`` names, in its order. That table lives in
    the registry so that listing names imports no metric; each of its targets must be a Metric
    of this module registered under its own name."""
    from hamcheck.registry import BUILTIN_METRICS

    out = []
    for name, target in BUILTIN_METRICS.items():
        module, _, attr = target.partition(":")
        metric = globals().get(attr) if module == __name__ else None
        if not isinstance(metric, Metric) or metric.name != name:
            raise RegistryError(
                f"built-in metric {name!r}: its target {target!r} is not a Metric of "
                f"{__name__} called {name!r}"
            )
        out.append(metric)
    return tuple(out)


#: The built-in metrics, in report order: those of the registry's table.
BUILTIN: tuple[Metric, ...] = _builtin_metrics()
#: The order of the built-in columns in ``hamcheck eval``'s table (``table=True``); plugin
#: table columns follow, in the order of :func:`metrics_for`. NMSE_q first: it is scale-free
#: (holding still scores ~4 against near-linear motion).
TABLE_ORDER = ("nmse_q", "rmse_q", "rmse_p", "hamres_robust", "hamres_oracle_robust")


# --- lookups --------------------------------------------------------------------------------


def _check_scope(scope: str) -> str:
    if scope not in SCOPES:
        raise InputError(f"unknown metric scope {scope!r}: one of {', '.join(SCOPES)}")
    return scope


def plugin_metrics() -> list[Metric]:
    """The Metric objects registered in the ``metrics`` registry besides the built-ins
    (entry points of ``hamcheck.metrics`` and runtime registrations), by name. A registered
    object that is not a Metric (a plain function) declares no columns and is left out; a
    plugin that clashes or fails to import raises its one-line RegistryError."""
    from hamcheck import registry

    reg = registry.metrics
    builtin = {registry.BUILTIN}
    names = dict.fromkeys(e.name for e in reg.entries() if e.origin not in builtin)
    out = []
    for name in names:
        obj = reg.get(name)
        if isinstance(obj, Metric) and all(obj is not m for m in BUILTIN):
            out.append(obj)
    return out


def metrics_for(scope: str, *, plugins: bool = True) -> list[Metric]:
    """The metrics with a column in ``scope``: the built-ins in report order, then plugins."""
    _check_scope(scope)
    metrics = [*BUILTIN, *(plugin_metrics() if plugins else ())]
    _check_unique(metrics)
    return [m for m in metrics if m.in_scope(scope)]


def _check_unique(metrics: list[Metric]) -> None:
    seen: dict[str, str] = {}
    for m in metrics:
        for c in m.columns:
            if c.name in seen:
                raise RegistryError(
                    f"metric {m.name!r} declares column {c.name!r}, which metric "
                    f"{seen[c.name]!r} already has; a column name can be used once"
                )
            seen[c.name] = m.name


def columns_for(scope: str, *, plugins: bool = True) -> tuple[Column, ...]:
    """The columns computed in ``scope``, in order."""
    return tuple(
        c for m in metrics_for(scope, plugins=plugins) for c in m.columns if scope in c.scopes
    )


def column_names(scope: str, *, plugins: bool = True) -> tuple[str, ...]:
    """The names of :func:`columns_for` (what a CSV of that scope holds, in order)."""
    return tuple(c.name for c in columns_for(scope, plugins=plugins))


def table_columns(*, plugins: bool = True) -> tuple[Column, ...]:
    """The columns of ``hamcheck eval``'s table: built-ins in :data:`TABLE_ORDER`, then the
    ``table=True`` columns of plugin metrics."""
    shown = [c for c in columns_for("eval", plugins=plugins) if c.table]
    rank = {name: i for i, name in enumerate(TABLE_ORDER)}
    return tuple(sorted(shown, key=lambda c: rank.get(c.name, len(rank))))  # stable for plugins


def all_columns(*, plugins: bool = True) -> tuple[Column, ...]:
    """Every column of every metric, in report order."""
    metrics = [*BUILTIN, *(plugin_metrics() if plugins else ())]
    _check_unique(metrics)
    return tuple(c for m in metrics for c in m.columns)


def column(name: str, *, plugins: bool = True) -> Column:
    """The column called ``name``; ``plugins=False`` looks among the built-ins only (imports
    no plugin)."""
    known = {c.name: c for c in all_columns(plugins=plugins)}
    if name not in known:
        from hamcheck.registry import unknown_name_error

        raise unknown_name_error("metric column", name, known)
    return known[name]


def missing_columns(
    fieldnames: Iterable[str], scope: str, *, optional: Iterable[str] = (), plugins: bool = False
) -> list[str]:
    """The columns of ``scope`` a file's header lacks, ``optional`` ones aside. Plugin
    columns are left out unless ``plugins``: a file made without a plugin installed is still
    whole."""
    have, skip = set(fieldnames), set(optional)
    return [
        c.name
        for c in columns_for(scope, plugins=plugins)
        if c.name not in skip and c.name not in have
    ]


# --- computing ------------------------------------------------------------------------------


def compute(inputs: MetricInputs, scope: str) -> dict[str, np.ndarray]:
    """Every column of ``scope`` for the batch, in :func:`columns_for` order:
    {name: [N] float64}. Trajectories in batches, with the warnings as notes:
    :func:`hamcheck.scoring.batches.metrics_in_batches`."""
    _check_scope(scope)
    out: dict[str, np.ndarray] = {}
    for metric in metrics_for(scope):
        values = metric.compute(inputs)
        for c in metric.columns:
            if scope in c.scopes:
                out[c.name] = values[c.name]
    return out
