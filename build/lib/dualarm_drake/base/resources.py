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


def scenario_path(given: str) -> Path:
    """``--scenario_file``: the path as given if it exists, else the packaged scenario file of
    that name when the path is a bare name or ``diagrams/NAME`` (so the README's commands
    work from any folder once the package is installed)."""
    path = Path(given)
    if path.exists():
        return path
    parts = path.parts
    if len(parts) == 1 or (len(parts) == 2 and parts[0] == "diagrams"):
        packaged = diagrams_dir() / path.name
        if packaged.is_file():
            return packaged
    return path
