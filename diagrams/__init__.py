"""Package data: the scenario files and their Graphviz exports (``base.resources``)."""
