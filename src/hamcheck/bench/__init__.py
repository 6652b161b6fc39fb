"""Speed benchmarks. Each reports a ratio against a baseline measured in the same run, so the
figures mean something on any machine; tests never assert wall-clock times. ``frontier``
puts quality beside the cost: median errors against seconds per trajectory, with which method
reaches a matched error at less cost (``matched``)."""
