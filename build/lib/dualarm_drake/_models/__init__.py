"""Package data: the iiwa14 robot description (``dualarm_drake.base.resources``)."""
