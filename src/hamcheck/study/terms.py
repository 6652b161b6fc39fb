"""The terms every part of ``results.md`` shares: the torque policies, the metric columns the
claim tables discuss, and the names of the guidance energies the study runs."""

from __future__ import annotations

from hamcheck.data.policies import OPEN_LOOP
from hamcheck.metrics.catalog import column

#: The study's policies: the paper's four, in the order of eval's test seeds.
POLICIES = OPEN_LOOP
#: The columns the claim tables discuss, (label, column): labels from the metrics catalog.
STUDY_COLUMNS = ("rmse_q", "rmse_p", "hamres_robust", "hamres_oracle_robust")
METRICS = tuple((column(name, plugins=False).label, name) for name in STUDY_COLUMNS)
#: The oracle's robust HamRes: the column the verdicts hold guidance to, besides RMSE_q.
ORACLE = "hamres_oracle_robust"
ORACLE_LABEL = column(ORACLE, plugins=False).label

#: The guidance energies of the study's runs, as the tables name them.
PAPER = "paper's (λ = 1, lag 1)"
LAGGED = "lagged (λ = 1e4 for SNIS, lag 100)"
MOMENTUM = "lagged, momentum form (λ = 1e4, lag 100, --energy-form momentum)"
