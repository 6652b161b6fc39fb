"""Streaming per-group summaries of per-trajectory metric values (numpy only).

An evaluation scores trajectories batch by batch and feeds the [N] metric arrays here; the
trajectories themselves can be dropped straight away. Per (group, metric) it reports n, mean,
median, p25, p75, p99 and a bootstrap 95% CI of the median, and for two groups scored on the
same samples (guided vs unguided) the paired ratio of medians with its bootstrap CI.

Memory and exactness
--------------------
By default every finite value is kept in a compact float64 buffer with its int64 sample key:
16 bytes per value, so 10^5 trajectories x 14 metrics is about 22 MB, while the trajectories
behind them (10^5 x 1000 steps x 3 dof x q, p, tau) would be 7 GB. Everything is then exact:
quantiles are numpy's (``np.quantile``, linear interpolation) over all values.

With ``capacity=k`` each (group, metric) keeps at most k values: a *coordinated bottom-k
sample*, the k samples whose keys have the smallest seeded hash. n, n_nan and mean stay exact
over everything seen; quantiles and CIs are then estimates from a uniform random subsample of
k values (exact while n <= k; ``summary`` marks rows with ``exact``). Because the hash depends
only on the key, two groups keep the same sample keys, so paired ratios still find their pairs.

NaN values (e.g. an NMSE whose reference is constant) are counted in ``n_nan`` and left out of
every statistic. Results are deterministic for a given ``seed`` and independent of the order in
which summaries are asked for.
"""

from __future__ import annotations

from collections.abc import Hashable, Iterable, Mapping
from typing import Any

import numpy as np

from hamcheck.errors import InputError

QUANTILES = {"p25": 0.25, "median": 0.5, "p75": 0.75, "p99": 0.99}
_BOOT_CHUNK_ELEMENTS = 1 << 22  # resample this many values at a time: bounded memory


def _mix64(keys: np.ndarray, seed: int) -> np.ndarray:
    """splitmix64 finaliser of key XOR seed: a fixed pseudo-random priority per sample key."""
    with np.errstate(over="ignore"):
        z = keys.astype(np.uint64) ^ np.uint64(seed & 0xFFFFFFFFFFFFFFFF)
        z = z + np.uint64(0x9E3779B97F4A7C15)
        z = (z ^ (z >> np.uint64(30))) * np.uint64(0xBF58476D1CE4E5B9)
        z = (z ^ (z >> np.uint64(27))) * np.uint64(0x94D049BB133111EB)
        return z ^ (z >> np.uint64(31))


class _Column:
    """Values and keys of one (group, metric): exact counters plus a (bounded) buffer."""

    def __init__(self, capacity: int | None, seed: int):
        self.capacity, self.seed = capacity, seed
        self.n = 0
        self.n_nan = 0
        self.total = 0.0
        self._values: list[np.ndarray] = []
        self._keys: list[np.ndarray] = []
        self._stored = 0

    def add(self, values: np.ndarray, keys: np.ndarray) -> None:
        finite = np.isfinite(values)
        self.n_nan += int((~finite).sum())
        values, keys = values[finite], keys[finite]
        self.n += values.size
        # Summed in order, value after value: the mean is the same however the values were
        # split into batches (numpy's pairwise sum would round by the batch's size).
        self.total = float(np.add.accumulate(np.concatenate(([self.total], values)))[-1])
        self._values.append(values.copy())
        self._keys.append(keys.copy())
        self._stored += values.size
        if self.capacity is not None and self._stored > 2 * self.capacity:
            self._prune()  # amortised: prune only when the buffer doubles

    def _prune(self) -> None:
        values, keys = self.arrays()
        if values.size > self.capacity:
            keep = np.argpartition(_mix64(keys, self.seed), self.capacity - 1)[: self.capacity]
            keep.sort()
            values, keys = values[keep], keys[keep]
        self._values, self._keys, self._stored = [values], [keys], values.size

    def arrays(self) -> tuple[np.ndarray, np.ndarray]:
        if len(self._values) != 1:
            v = np.concatenate(self._values) if self._values else np.empty(0)
            k = np.concatenate(self._keys) if self._keys else np.empty(0, np.int64)
            self._values, self._keys = [v], [k]
        return self._values[0], self._keys[0]

    def sample(self) -> tuple[np.ndarray, np.ndarray]:
        if self.capacity is not None and self._stored > self.capacity:
            self._prune()
        return self.arrays()


# Long as a class, short per method: adding, the statistics and the paired ratios all read
# one store of values per group.
class GroupedSummary:
    """Accumulates [N] metric arrays per group and summarises them.

    ``group`` is any hashable, typically a tuple such as (method, policy, length).
    ``keys`` identify samples within a group (e.g. the test-set index); without them a group's
    samples are numbered 0, 1, 2, ... in arrival order, so a guided and an unguided group fed
    in the same order pair up. ``n_boot`` bootstrap resamples, ``ci`` the interval's coverage.
    """

    def __init__(
        self, *, capacity: int | None = None, n_boot: int = 2000, ci: float = 0.95, seed: int = 0
    ):
        if capacity is not None and capacity < 1:
            raise InputError(f"capacity must be a positive integer or None, got {capacity}")
        if n_boot < 1 or not 0 < ci < 1:
            raise InputError(f"need n_boot >= 1 and 0 < ci < 1, got {n_boot}, {ci}")
        self.capacity, self.n_boot, self.ci, self.seed = capacity, int(n_boot), float(ci), seed
        self._columns: dict[tuple[Hashable, str], _Column] = {}
        self._next_key: dict[Hashable, int] = {}

    # ------------------------------------------------------------ feeding

    def add(self, group: Hashable, values: Mapping[str, Any], keys: Any = None) -> None:
        """Add one batch: ``values`` maps metric name -> [N] array (all the same N)."""
        arrays = {m: np.asarray(v, dtype=np.float64).reshape(-1) for m, v in values.items()}
        sizes = {a.size for a in arrays.values()}
        if len(sizes) > 1:
            raise InputError(f"metric arrays of one batch differ in length: {sorted(sizes)}")
        n = sizes.pop() if sizes else 0
        if keys is None:
            start = self._next_key.get(group, 0)
            keys = np.arange(start, start + n, dtype=np.int64)
            self._next_key[group] = start + n
        else:
            keys = np.asarray(keys).reshape(-1)
            if keys.size != n or not np.issubdtype(keys.dtype, np.integer):
                raise InputError(f"keys must be {n} integers, got {keys.size} of {keys.dtype}")
            keys = keys.astype(np.int64)
        for metric, arr in arrays.items():
            column = self._columns.get((group, metric))
            if column is None:
                column = self._columns[(group, metric)] = _Column(self.capacity, self.seed)
            column.add(arr, keys)

    def groups(self) -> list[Hashable]:
        return list(dict.fromkeys(g for g, _ in self._columns))

    def metrics(self) -> list[str]:
        return list(dict.fromkeys(m for _, m in self._columns))

    # ------------------------------------------------------------ statistics

    def _column(self, group: Hashable, metric: str) -> _Column:
        try:
            return self._columns[(group, metric)]
        except KeyError:
            raise InputError(f"no values for group {group!r}, metric {metric!r}") from None

    def _percentile_ci(self, stats: np.ndarray) -> tuple[float, float]:
        stats = stats[np.isfinite(stats)]
        if stats.size == 0:
            return float("nan"), float("nan")
        alpha = (1 - self.ci) / 2
        lo, hi = np.quantile(stats, [alpha, 1 - alpha])
        return float(lo), float(hi)

    def _bootstrap(self, n: int, statistic) -> np.ndarray:
        """statistic(index [b, n]) -> [b] for n_boot resamples with replacement, chunked."""
        rng = np.random.default_rng(self.seed)  # fresh per call: order-independent results
        chunk = max(1, _BOOT_CHUNK_ELEMENTS // max(n, 1))
        out = []
        for start in range(0, self.n_boot, chunk):
            b = min(chunk, self.n_boot - start)
            out.append(statistic(rng.integers(0, n, size=(b, n))))
        return np.concatenate(out)

    def stats(self, group: Hashable, metric: str) -> dict[str, Any]:
        column = self._column(group, metric)
        values, _ = column.sample()
        row: dict[str, Any] = {
            "group": group,
            "metric": metric,
            "n": column.n,
            "n_nan": column.n_nan,
            "mean": column.total / column.n if column.n else float("nan"),
            "exact": values.size == column.n,
        }
        if values.size == 0:
            row.update(dict.fromkeys([*QUANTILES, "median_ci_low", "median_ci_high"], np.nan))
            return row
        for name, value in zip(
            QUANTILES, np.quantile(values, list(QUANTILES.values())), strict=True
        ):
            row[name] = float(value)
        medians = self._bootstrap(values.size, lambda idx: np.median(values[idx], axis=1))
        row["median_ci_low"], row["median_ci_high"] = self._percentile_ci(medians)
        return row

    def summary(self, metrics: Iterable[str] | None = None) -> list[dict[str, Any]]:
        """One row per (group, metric), in first-seen order (see :meth:`stats` for the keys)."""
        wanted = None if metrics is None else set(metrics)
        return [self.stats(g, m) for (g, m) in self._columns if wanted is None or m in wanted]

    def paired_ratio(self, numerator: Hashable, denominator: Hashable, metric: str) -> dict:
        """median(numerator) / median(denominator) over samples present (finite) in both.

        E.g. numerator = the guided group, denominator = the unguided one: below 1 means
        guidance lowered the metric. The CI resamples *pairs* (the same index into both), so
        it accounts for the per-sample correlation. A zero denominator median gives inf/NaN.
        """
        xa, ka = self._column(numerator, metric).sample()
        xb, kb = self._column(denominator, metric).sample()
        for name, k in ((numerator, ka), (denominator, kb)):
            if np.unique(k).size != k.size:
                raise InputError(f"group {name!r} has repeated sample keys for {metric!r}")
        _, ia, ib = np.intersect1d(ka, kb, assume_unique=True, return_indices=True)
        a, b = xa[ia], xb[ib]
        row = {"numerator": numerator, "denominator": denominator, "metric": metric}
        row["n_pairs"] = int(a.size)
        if a.size == 0:
            return {**row, "ratio": np.nan, "ci_low": np.nan, "ci_high": np.nan}
        with np.errstate(divide="ignore", invalid="ignore"):
            row["ratio"] = float(np.median(a) / np.median(b))
            ratios = self._bootstrap(
                a.size, lambda idx: np.median(a[idx], axis=1) / np.median(b[idx], axis=1)
            )
        row["ci_low"], row["ci_high"] = self._percentile_ci(ratios)
        return row
