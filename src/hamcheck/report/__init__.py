"""Reports of an evaluation run: the stdout table (``table``) and the figures (``figures``).

Both work from the run's files alone (``metrics.csv``, ``results.json`` or ``config.json``,
``samples.npz``, an optional ``latency.json``), so ``hamcheck report DIR`` rebuilds them
without recomputing anything. matplotlib is imported only by ``figures``, on standalone
``Figure`` objects: the backend is never changed.
"""
