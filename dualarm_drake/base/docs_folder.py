"""Copies of generated files in a documentation folder (``--docs DIR``, ``docs/``).

A documentation folder is the user's (the repository's ``docs/`` holds hand-written pages
next to the generated figures), so it carries no result marker. Instead its manifest
``DIR/.dualarm-docs.json`` lists each file dualarm copied there with the SHA-256 of what it
wrote. A file of the same name is replaced only if it is a regular file of this user whose
content still has a listed hash: a file dualarm did not write, or one edited since, is never
overwritten (like ``git checkout`` refusing to clobber local changes). Everything is checked
before anything is written; the folder is locked while it is written; every file is written
atomically through a temporary file renamed into place (a link at the name is replaced, never
followed).
"""

from __future__ import annotations

import errno
import hashlib
import json
import os
import stat
from collections.abc import Mapping
from pathlib import Path

from dualarm_drake.base import results

MANIFEST = ".dualarm-docs.json"
MANIFEST_KEY = "dualarm_drake_docs"
"""``{MANIFEST_KEY: {name: {"sha256": [...], "command": ...}}}``: the hashes each copy may
have, and the command that regenerates it. A name holds two hashes only while a copy is being
written (the old and the new content): a command killed halfway leaves every file
recognisable."""
MAX_MANIFEST_BYTES = 1_000_000
MAX_COPY_BYTES = 200_000_000
"""A copied file is read whole; a larger one is not a figure."""


def _digest(data: bytes) -> str:
    return hashlib.sha256(data).hexdigest()


def _read_manifest(fd: int, shown: Path) -> dict[str, dict]:
    """The manifest of the folder open as ``fd`` ({} if there is none); a damaged or foreign
    one is refused rather than trusted or replaced."""
    try:
        mfd = os.open(MANIFEST, os.O_RDONLY | os.O_NOFOLLOW | os.O_NONBLOCK | os.O_CLOEXEC,
                      dir_fd=fd)
    except FileNotFoundError:
        return {}
    except OSError as err:
        raise results.OutputExistsError(
            f"{shown / MANIFEST}: cannot read dualarm's list of its copies: {err.strerror}; "
            "move it away") from err
    with os.fdopen(mfd, "rb") as f:
        st = os.fstat(f.fileno())
        data = f.read(MAX_MANIFEST_BYTES + 1) if stat.S_ISREG(st.st_mode) else b""
    entry = None
    if st.st_uid == os.geteuid() and 0 < len(data) <= MAX_MANIFEST_BYTES:
        try:
            entry = json.loads(data.decode("utf-8")).get(MANIFEST_KEY)
        except (ValueError, AttributeError, RecursionError):
            entry = None
    ok = isinstance(entry, dict) and all(
        isinstance(k, str) and isinstance(v, dict) and isinstance(v.get("sha256"), list)
        and all(isinstance(h, str) for h in v["sha256"]) and isinstance(v.get("command"), str)
        for k, v in entry.items())
    if not ok:
        raise results.OutputExistsError(
            f"{shown / MANIFEST}: is not dualarm's list of its copies (damaged, or not this "
            "user's); move it away")
    return entry


def _refusal(folder: Path, name: str, manifest: Mapping[str, dict]) -> str | None:
    """Why ``folder/name`` must not be replaced (None: it is absent, or a regular file of
    this user whose content has a hash the manifest lists for it)."""
    hashes = manifest.get(name, {}).get("sha256", [])
    why = results.own_file_refusal(folder / name, lambda data: _digest(data) in hashes,
                                   limit=MAX_COPY_BYTES + 1)
    if why == results.NOT_RECOGNISED:
        return ("it has changed since dualarm wrote it" if hashes
                else f"dualarm did not write it ({MANIFEST} does not list it)")
    return why


def _check_names(fd: int, path: Path, shown: Path, names) -> dict[str, dict]:
    """The manifest of the folder open as ``fd``, after checking that each of ``names`` may
    be written there (``results.OutputExistsError`` naming the first that may not)."""
    manifest = _read_manifest(fd, shown)
    for name in names:
        why = _refusal(path, name, manifest)
        if why is not None:
            raise results.OutputExistsError(
                f"{shown / name}: will not replace it: {why}; move it away (or restore it), "
                "or choose another --docs folder")
    return manifest


def _open_folder(shown: Path, path: Path) -> int:
    """A descriptor of the existing documentation folder ``path``, refusing a link, a file,
    another user's folder or one that others can write into."""
    try:
        fd = results._open_dir(path)
    except OSError as err:
        if err.errno in (errno.ELOOP, errno.ENOTDIR):
            kind = results._kind_of(os.lstat(path).st_mode)
            raise results.OutputExistsError(
                f"{shown}: will not write into it: it is a {kind}, not a folder") from err
        raise OSError(err.errno, f"cannot open the folder: {err.strerror}", str(shown)) from err
    why = results._not_mine(os.fstat(fd), private=False)
    if why is not None:
        results._close(fd)
        raise results.OutputExistsError(f"{shown}: will not write into it: {why}")
    return fd


def check_copies(folder: str | Path, names) -> None:
    """Refuse now (``results.OutputExistsError``) what ``write_copies`` of ``names`` into
    ``folder`` would refuse later: a command checks its ``--docs`` folder before its runs."""
    shown = Path(folder)
    path = Path(os.path.abspath(shown))
    if not os.path.lexists(path):
        results._check_parent(path.parent, shown)
        return
    fd = _open_folder(shown, path)
    try:
        _check_names(fd, path, shown, names)
    finally:
        results._close(fd)


def _write_manifest(folder: Path, manifest: Mapping[str, dict]) -> None:
    results.save_json(folder / MANIFEST, {
        "about": "the files dualarm copied into this folder, each with the SHA-256 of what it "
                 "wrote and the command that regenerates it; dualarm replaces only a file "
                 "whose content still matches",
        MANIFEST_KEY: dict(sorted(manifest.items()))})


def write_copies(folder: str | Path, copies: Mapping[str, bytes], command: str) -> list[Path]:
    """Write each ``copies[name]`` to ``folder/name``, checked first as the module says.

    ``folder`` is created if missing; an existing one must be a real folder (not a link) of
    this user that others cannot write into. ``command`` is recorded in the manifest as the
    command that regenerates the copies. Raises ``results.OutputExistsError`` (nothing written)
    naming the first file that must not be replaced, ``results.OutputBusyError`` if another
    command is writing the folder. Returns the paths written.
    """
    shown = Path(folder)
    path = Path(os.path.abspath(shown))
    for name in copies:
        if not name or "/" in name or name in (".", "..", MANIFEST):
            raise ValueError(f"not a file name for a copy: {name!r}")
    results._check_parent(path.parent, shown)
    results._make_parents(path.parent, shown)
    try:
        os.mkdir(path, results._dir_mode())
    except FileExistsError:
        pass
    except OSError as err:
        raise OSError(err.errno, f"cannot create {shown}: {err.strerror}", str(shown)) from err
    fd = _open_folder(shown, path)
    try:
        if not results._lock(fd):
            raise results.OutputBusyError(f"{shown}: another dualarm command is writing its "
                                          "copies there now; wait for it to end")
        manifest = _check_names(fd, path, shown, copies)
        new = {name: _digest(data) for name, data in copies.items()}
        # First list old and new hashes (a kill mid-way leaves every file recognised), then
        # write, then keep only the new ones.
        pending = dict(manifest)
        for name, h in new.items():
            old = manifest.get(name, {}).get("sha256", [])
            pending[name] = {"sha256": sorted(set(old) | {h}), "command": command}
        _write_manifest(path, pending)
        written = []
        for name, data in copies.items():
            results.write_bytes_atomic(path / name, data)
            written.append(shown / name)
        _write_manifest(path, {**manifest, **{n: {"sha256": [h], "command": command}
                                               for n, h in new.items()}})
        return written
    finally:
        results._close(fd)


def stale_copies(folder: str | Path) -> list[str]:
    """The files the manifest of ``folder`` lists whose content no longer has a listed hash
    (or that are missing): empty when the committed copies are what dualarm wrote."""
    path = Path(folder)
    fd = results._open_dir(path)
    try:
        manifest = _read_manifest(fd, path)
        return sorted(n for n in manifest if not os.path.lexists(path / n)
                      or _refusal(path, n, manifest) is not None)
    finally:
        results._close(fd)
