"""Package data: the scenario files and their Graphviz exports (``dualarm_drake.base.resources``)."""
