"""The quality-cost frontier behind ``hamcheck bench frontier``: median errors against seconds
per trajectory, one point per (method, settings, batch).

The package, one module per job: ``methods`` (the grid's methods, loaded before anything is
timed), ``measure`` (the grid and its points measured: quality and cost), ``from_runs`` (the
points of a finished ``hamcheck eval`` run), ``matched`` (which method reaches a matched error
at less cost), ``files`` (frontier.json, frontier.csv and the check on ``--out``) and
``report`` (the figure and the stdout table, drawn from frontier.json alone).
"""
