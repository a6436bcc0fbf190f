"""Files: logs <-> npz, metrics json, resolved scenario yaml; atomic writes, no clobbering."""

from __future__ import annotations

import json
import os
import platform
import shutil
import tempfile
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

import numpy as np

from dualarm_drake import __version__


class OutputExistsError(FileExistsError):
    """The output folder exists and the caller did not ask to replace it."""


def package_versions() -> dict[str, str]:
    """Versions of everything that decides a result (written beside every result)."""
    from importlib.metadata import PackageNotFoundError, version

    import matplotlib
    import numba

    try:  # pydrake has no __version__; the wheel's metadata has it
        drake = version("drake")
    except PackageNotFoundError:
        drake = "unknown"
    return {
        "dualarm_drake": __version__,
        "drake": drake,
        "numpy": np.__version__,
        "matplotlib": matplotlib.__version__,
        "numba": numba.__version__,  # compiles the per-tick kernels
        "python": platform.python_version(),
    }


def git_revision() -> str | None:
    """The project's git commit (``+dirty`` with uncommitted changes), None outside git."""
    import subprocess

    root = Path(__file__).resolve().parents[1]
    try:
        rev = subprocess.run(["git", "rev-parse", "HEAD"], cwd=root, capture_output=True,
                             text=True, timeout=10)
        if rev.returncode != 0:
            return None
        dirty = subprocess.run(["git", "status", "--porcelain", "--untracked-files=no"],
                               cwd=root, capture_output=True, text=True, timeout=10)
    except (OSError, subprocess.SubprocessError):
        return None
    return rev.stdout.strip() + ("+dirty" if dirty.stdout.strip() else "")


def provenance() -> dict[str, str]:
    """versions.json: ``package_versions()`` plus pyyaml, the platform and the git commit.

    With the resolved scenario.yaml beside it this is what a rerun needs: runs draw no random
    numbers, so the same scenario on the same versions gives a bit-identical log.npz.
    """
    import yaml

    out = package_versions()
    out["pyyaml"] = yaml.__version__
    out["platform"] = f"{platform.system()} {platform.machine()}"
    rev = git_revision()
    if rev is not None:
        out["git"] = rev
    return out


@contextmanager
def output_folder(path: str | Path, force: bool = False) -> Iterator[Path]:
    """Yield a temporary sibling folder; on success it is renamed to ``path``.

    An existing ``path`` raises OutputExistsError unless ``force``. On failure the partial
    folder is kept next to ``path`` as ``<name>.partial`` for inspection, never as ``path``.
    """
    path = Path(path)
    if path.exists() and not force:
        raise OutputExistsError(f"{path}: output folder exists (pass --force to replace it)")
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=f".{path.name}.", dir=path.parent))
    try:
        yield tmp
    except BaseException:
        partial = path.with_name(path.name + ".partial")
        shutil.rmtree(partial, ignore_errors=True)
        tmp.rename(partial)
        raise
    if path.exists():
        old = path.with_name(f".{path.name}.old.{os.getpid()}")
        path.rename(old)
        tmp.rename(path)
        shutil.rmtree(old, ignore_errors=True)
    else:
        tmp.rename(path)


def write_text_atomic(path: str | Path, text: str) -> None:
    """Write ``text`` to a temporary file in the same folder, then rename it into place."""
    path = Path(path)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", dir=path.parent)
    with os.fdopen(fd, "w") as f:
        f.write(text)
    os.replace(tmp, path)


def save_logs(path: str | Path, arrays: dict[str, np.ndarray]) -> None:
    """Save log arrays as an uncompressed npz (atomic)."""
    path = Path(path)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".npz", dir=path.parent)
    with os.fdopen(fd, "wb") as f:
        np.savez(f, **arrays)
    os.replace(tmp, path)


def load_logs(path: str | Path) -> dict[str, np.ndarray]:
    """Load the arrays of a ``log.npz``."""
    with np.load(path) as data:
        return {k: data[k] for k in data.files}


def save_json(path: str | Path, data: dict) -> None:
    """Write ``data`` as indented JSON (atomic)."""
    write_text_atomic(path, json.dumps(data, indent=2, sort_keys=True) + "\n")
