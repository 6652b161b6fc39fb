"""The reproduction study: ``hamcheck reproduce`` runs it stage by stage
(:mod:`hamcheck.study.reproduce`: simulate, train, eval, latency) and writes ``results.md``
from its run folders (:mod:`hamcheck.study.page`): one module per claim of the paper
(:mod:`hamcheck.study.claims`), the paper authors' own figures as data (``published.toml``).

It sits above the evaluation pipeline and the report: it reads evaluated runs and draws on
their tables, so nothing below imports it.
"""
