"""The package's data: the iiwa14 model (``models/``) and the scenario files (``diagrams/``).

Both folders sit at the repository's top level and are installed as the data packages
``dualarm_drake._models`` and ``dualarm_drake._diagrams`` (``pyproject.toml``), so they are
found the same way in a source checkout, an editable install and a wheel.
"""

from __future__ import annotations

from importlib import resources
from pathlib import Path


def _folder(package: str) -> Path:
    return Path(str(resources.files(package)))


def models_dir() -> Path:
    """The folder of the robot description files (``iiwa14_dh.urdf``)."""
    return _folder("dualarm_drake._models")


def diagrams_dir() -> Path:
    """The folder of the scenario files (``circle_transport.yaml``, ...) and Graphviz exports."""
    return _folder("dualarm_drake._diagrams")
