"""Speed benchmarks. Each reports a ratio against a baseline measured in the same run, so the
figures mean something on any machine; tests never assert wall-clock times. Quality beside
the cost (``hamcheck bench frontier``) is :mod:`hamcheck.frontier`."""
