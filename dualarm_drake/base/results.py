"""Result folders and every write: no clobbering, atomic writes.

A command's result folder (``output_folder``) or the folder it works in (``claim_folder``,
``claim_names``, ``guarded_write``), recognised by the marker ``versions.json``; single
files that mark themselves (``own_file_refusal``, ``replace_own_file``); atomic writes of
text, bytes, logs (npz) and JSON.
"""

from __future__ import annotations

import dataclasses
import errno
import fcntl
import functools
import json
import os
import shutil
import stat
import tempfile
import threading
from collections.abc import Callable, Iterable, Iterator
from contextlib import contextmanager
from pathlib import Path

import numpy as np

from dualarm_drake.base.provenance import provenance

MARKER_FILE = "versions.json"
MARKER_KEY = "dualarm_drake_output"
"""``versions.json`` of every folder ``output_folder`` writes has this key: ``{"kind": ...,
"files": [every file and folder it wrote, relative, folders ending in "/"]}``. ``--force``
replaces only a folder with this marker and nothing else in it."""
WORK_SUFFIX = ".dualarm-tmp"
MAX_MARKER_BYTES = 50_000_000


class OutputExistsError(FileExistsError):
    """The output exists and the caller did not ask to replace it, or it cannot be replaced
    (``--force`` replaces only a result folder this tool wrote)."""


class OutputBusyError(OutputExistsError):
    """Another dualarm process is writing the same output right now."""


def _kind_of(mode: int) -> str:
    for test, name in ((stat.S_ISREG, "file"), (stat.S_ISDIR, "folder"),
                       (stat.S_ISCHR, "character device"),
                       (stat.S_ISBLK, "block device"), (stat.S_ISFIFO, "FIFO (named pipe)"),
                       (stat.S_ISSOCK, "socket"), (stat.S_ISLNK, "symbolic link")):
        if test(mode):
            return name
    return "special file"


def read_marker(folder: Path) -> dict | None:
    """The ``MARKER_KEY`` entry of ``folder/versions.json``, or None if there is none."""
    marker = folder / MARKER_FILE
    try:
        st = os.lstat(marker)
        if not stat.S_ISREG(st.st_mode) or st.st_size > MAX_MARKER_BYTES:
            return None
        data = json.loads(marker.read_text(encoding="utf-8"))
    except (OSError, ValueError, RecursionError):  # a hostile marker: not ours
        return None
    entry = data.get(MARKER_KEY) if isinstance(data, dict) else None
    if not isinstance(entry, dict) or not isinstance(entry.get("files"), list):
        return None
    return entry


def _marker_name(folder: Path, path: str | Path) -> str:
    """``path`` as the marker lists it: relative to ``folder``, a folder with a trailing
    ``/`` when given so. Only the parent is resolved: a final symbolic link is not followed."""
    text = str(path)
    slash = "/" if text.endswith("/") else ""
    path = Path(text.rstrip("/"))
    if not path.is_absolute():
        return str(path) + slash
    rel = (path.parent.resolve() / path.name).relative_to(folder.resolve())
    return str(rel) + slash


def record_in_marker(folder: Path, paths: Iterable[str | Path]) -> None:
    """Add files written into a result folder (``dualarm render``'s pictures, a sweep's or a
    study's top-level files) to its marker: ``--force`` still recognises the folder as this
    tool's, and a later command may replace them. Names are relative to ``folder`` (or
    absolute paths inside it). A folder without the marker is left alone."""
    folder = Path(folder)
    entry = read_marker(folder)
    if entry is None:
        return
    names = {_marker_name(folder, p) for p in paths}
    if names <= set(entry["files"]):
        return
    data = json.loads((folder / MARKER_FILE).read_text(encoding="utf-8"))
    entry["files"] = sorted(set(entry["files"]) | names)
    data[MARKER_KEY] = entry
    save_json(folder / MARKER_FILE, data)


def _entries(folder: Path) -> list[str]:
    """Every file and folder under ``folder``, relative, folders with a trailing ``/``;
    symbolic links are entries, never followed."""
    out = []
    stack = [(folder, "")]
    while stack:
        here, prefix = stack.pop()
        with os.scandir(here) as it:
            for entry in it:
                rel = prefix + entry.name
                if entry.is_dir(follow_symlinks=False):
                    out.append(rel + "/")
                    stack.append((Path(entry.path), rel + "/"))
                else:
                    out.append(rel)
    return sorted(out)


def replace_refusal(path: str | Path) -> str | None:
    """Why ``--force`` must not replace ``path`` (None: it is a result folder this tool wrote,
    holding nothing else, and may be replaced).

    Refused: anything that is not a folder (a file, a device, a FIFO, a symbolic link), the
    working directory or a folder holding it, the home directory, a mount point, a non-empty
    folder without the marker ``versions.json`` (``MARKER_KEY``), and a marked folder holding
    any file or folder the marker does not list (a user's own file put into a result). An
    empty folder may be replaced.
    """
    path = Path(path)
    try:
        st = os.lstat(path)
    except FileNotFoundError:
        return None
    if not stat.S_ISDIR(st.st_mode):
        return f"it is a {_kind_of(st.st_mode)}, not a result folder"
    if st.st_uid != os.geteuid():  # a marker proves nothing: anyone can write one
        return f"it belongs to another user (uid {st.st_uid})"
    real = path.resolve()
    cwd = Path.cwd().resolve()
    if real == cwd or real in cwd.parents:
        return "it is the working directory" if real == cwd else "it holds the working directory"
    try:
        home = Path.home().resolve()
    except (RuntimeError, KeyError):  # no HOME and no passwd entry
        home = None
    if real == home:
        return "it is the home directory"
    if os.path.ismount(real):
        return "it is a mount point"
    try:
        empty = not any(os.scandir(path))
    except OSError as err:
        return f"it cannot be listed ({err.strerror})"
    if empty:
        return None  # nothing in it to lose (a folder made beforehand for the result)
    marker = read_marker(path)
    if marker is None:
        return (f"it has no {MARKER_FILE} with the '{MARKER_KEY}' key that dualarm writes into "
                "every result folder, so it is not one")
    wrote = set(marker["files"])
    foreign = [e for e in _entries(path) if e not in wrote]
    if foreign:
        more = f" (and {len(foreign) - 1} more)" if len(foreign) > 1 else ""
        return f"it holds {foreign[0]}{more}, which dualarm did not write"
    return None


def _check_target(path: Path, shown: Path, force: bool, held: bool = False) -> None:
    """Refuse ``path`` unless absent or, with ``force``, replaceable and not locked by another
    command (``held``: this command holds its lock already)."""
    if not os.path.lexists(path):
        return
    if not force:
        raise OutputExistsError(f"{shown}: output exists (pass --force to replace a result "
                                "folder dualarm wrote)")
    why = replace_refusal(path)
    if why is not None:
        raise OutputExistsError(f"{shown}: --force will not replace it: {why}; choose another "
                                "--output, or move it away yourself")
    if not held and _locked_by_another(path):
        raise OutputBusyError(f"{shown}: another dualarm command is working in it now (it is "
                              "locked); wait for it to end, or choose another --output")


def _locked_by_another(folder: Path) -> bool:
    """Whether another command holds ``folder``'s lock (a sweep claims its folder so)."""
    try:
        fd = _open_dir(folder)
    except OSError:
        return False
    try:
        if not _lock(fd):
            return True
        fcntl.flock(fd, fcntl.LOCK_UN)
        return False
    finally:
        _close(fd)


def _check_parent(parent: Path, shown: Path) -> None:
    """The nearest existing ancestor of ``parent`` must be a folder (``--output file/x``)."""
    for p in (parent, *parent.parents):
        if os.path.lexists(p):
            if not p.is_dir():
                raise NotADirectoryError(
                    errno.ENOTDIR, f"cannot create {shown}: {p} is not a folder", str(shown))
            return


_LOCK_FDS: set[int] = set()
"""Descriptors this process holds a folder lock on (``_lock``)."""
_REPLACING: set[int] = set()
"""Those of them that lock a result ``output_folder`` replaces (``_hold_target``)."""


def _drop_inherited_locks() -> None:
    """In a forked child: close its copies of the parent's lock descriptors. An ``flock`` is
    shared by every copy of a descriptor, so a forked child that outlives the command would
    otherwise keep the folder busy; closing a copy (never ``LOCK_UN``) leaves
    the parent's lock in place."""
    for fd in list(_LOCK_FDS):
        try:
            os.close(fd)
        except OSError:
            pass
    _LOCK_FDS.clear()
    _REPLACING.clear()
    _HELD.clear()


os.register_at_fork(after_in_child=_drop_inherited_locks)


def _lock(fd: int) -> bool:
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except BlockingIOError:
        return False
    _LOCK_FDS.add(fd)
    return True


@contextmanager
def folder_locked(folder: str | Path) -> Iterator[int]:
    """Hold the lock of the result folder ``folder`` for the block (the lock ``run --force``
    holds on the result it replaces, and ``claim_folder`` on a sweep's folder): a reader that
    writes into a result (``dualarm render``) and a command replacing it exclude each other.
    Shared when this process holds it already (``run`` rendering into its own work folder);
    ``OutputBusyError`` when another command does. Yields the folder's descriptor."""
    folder = Path(folder)
    try:
        fd = _open_dir(folder)
    except FileNotFoundError as err:
        raise FileNotFoundError(errno.ENOENT, "no such folder", str(folder)) from err
    except OSError as err:
        raise _refuse(folder, "it is not a folder (or a symbolic link to one)") from err
    try:
        st = os.fstat(fd)
        # (a result this process is replacing is not shared: it is about to go away)
        mine = any((h.st_dev, h.st_ino) == (st.st_dev, st.st_ino)
                   for h in map(os.fstat, list(_LOCK_FDS - _REPLACING)))
        if not mine and not _lock(fd):
            raise OutputBusyError(f"{folder}: another dualarm command is working in it now (it "
                                  "is locked); wait for it to end")
        yield fd
    finally:
        _close(fd)


def _close(fd: int) -> None:
    """Close ``fd`` (and with it a lock held on it)."""
    _LOCK_FDS.discard(fd)
    _REPLACING.discard(fd)
    os.close(fd)


_DIR_FLAGS = os.O_RDONLY | os.O_DIRECTORY | os.O_NOFOLLOW | os.O_CLOEXEC


def _open_dir(path: Path, dir_fd: int | None = None) -> int:
    """A descriptor of the folder ``path`` itself: a symbolic link there is refused (ELOOP),
    never followed."""
    return os.open(path, _DIR_FLAGS, dir_fd=dir_fd)


def _clear(fd: int) -> None:
    """Delete everything in the folder open as ``fd``, relative to it: a symbolic link is
    removed, never followed, and nothing outside the folder can be reached."""
    for name in os.listdir(fd):
        st = os.lstat(name, dir_fd=fd)
        if stat.S_ISDIR(st.st_mode):
            sub = _open_dir(Path(name), dir_fd=fd)
            try:
                _clear(sub)
            finally:
                os.close(sub)
            os.rmdir(name, dir_fd=fd)
        else:
            os.unlink(name, dir_fd=fd)


def _not_mine(st: os.stat_result, private: bool) -> str | None:
    """Why a folder with status ``st`` is not this user's to write into (None: it is).
    ``private``: a work folder, which nobody else may write into at all."""
    if st.st_uid != os.geteuid():
        return f"it belongs to another user (uid {st.st_uid})"
    open_to = st.st_mode & ((stat.S_IWGRP | stat.S_IWOTH) if private else stat.S_IWOTH)
    if open_to:
        who = "others" if open_to & stat.S_IWOTH else "its group"
        return f"{who} can write into it (mode {stat.S_IMODE(st.st_mode):o})"
    return None


def _umask() -> int:
    """The process's umask, read without changing it where Linux allows (setting it to read
    it, even briefly, would let another thread create a file with the wrong mode)."""
    try:
        with open("/proc/self/status", encoding="ascii") as f:
            for line in f:
                if line.startswith("Umask:"):
                    return int(line.split()[1], 8)
    except (OSError, ValueError):
        pass
    return _umask_once()


@functools.cache
def _umask_once() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def _dir_mode() -> int:
    """A published folder's mode: what ``mkdir`` would give under the umask, but never
    writable by others (a result another user can rewrite is not a result)."""
    return 0o777 & ~_umask() & ~stat.S_IWOTH


def _reserve(work: Path, shown: Path, parent_fd: int) -> int:
    """Create (or take over from a killed run) the work folder ``work`` and lock it.

    The lock is held until the result is in place, so a second writer of the same output is
    refused at its start (``OutputBusyError``) instead of racing at the final rename.

    The work folder is made 0o700. An existing one (a killed run's) is taken over only if it
    is a real folder (not a link), owned by this user, writable by nobody else, and empty or
    marked; anything else (another user's folder, planted in a shared ``/tmp`` to redirect
    the run's writes) is refused and left alone. The fixed name is kept, rather than a fresh
    ``mkdtemp`` name, because it is what makes a second writer of the same output find the
    first one's lock, and what lets a killed run's leftovers be found and reused.
    """
    busy = OutputBusyError(f"{shown}: another dualarm process is writing it now (its work "
                           f"folder {work} is locked); wait for it or choose another --output")
    try:
        os.mkdir(work.name, 0o700, dir_fd=parent_fd)
        created = True
    except FileExistsError:
        created = False
    except OSError as err:
        raise OSError(err.errno, f"cannot write into {work.parent}: {err.strerror}",
                      str(shown)) from err
    try:
        fd = _open_dir(Path(work.name), dir_fd=parent_fd)
    except OSError as err:
        raise OutputExistsError(f"{work}: exists and is not a dualarm work folder; remove "
                                "it") from err
    try:
        why = _not_mine(os.fstat(fd), private=True)
        if why is not None:
            raise OutputExistsError(f"{work}: exists and is not used: {why}; remove it, or "
                                    "choose another --output")
        if not _lock(fd):
            raise busy
        if not created:  # left by a run that was killed (SIGKILL): reuse it, if it is ours
            if read_marker(work) is None and os.listdir(fd):
                raise OutputExistsError(f"{work}: exists and was not written by dualarm; "
                                        "remove it")
            _clear(fd)
    except BaseException:
        _close(fd)
        raise
    return fd


def _write_marker(folder: Path, kind: str, files: list[str], versions: dict) -> None:
    data = dict(versions)
    data[MARKER_KEY] = {"kind": kind, "files": files}
    save_json(folder / MARKER_FILE, data)


def _seal(folder: Path, kind: str, versions: dict) -> None:
    """Rewrite the marker with the list of everything in ``folder`` (itself included)."""
    files = _entries(folder)
    if MARKER_FILE not in files:
        files = sorted([*files, MARKER_FILE])
    _write_marker(folder, kind, files, versions)


def _exchange(a: str, b: str, dir_fd: int) -> bool:
    """Atomically swap the entries ``a`` and ``b`` of the folder open as ``dir_fd`` (Linux
    renameat2 RENAME_EXCHANGE); False if unsupported."""
    import ctypes

    try:
        libc = ctypes.CDLL(None, use_errno=True)
        renameat2 = libc.renameat2
    except (OSError, AttributeError):
        return False
    rename_exchange = 2
    rc = renameat2(dir_fd, os.fsencode(a), dir_fd, os.fsencode(b), rename_exchange)
    if rc != 0:
        err = ctypes.get_errno()
        if err in (errno.EINVAL, errno.ENOSYS, errno.EOPNOTSUPP):
            return False
        raise OSError(err, os.strerror(err), str(b))
    return True


def _free_partial(path: Path) -> Path:
    """``<name>.partial``, replacing an older one only if dualarm wrote it."""
    partial = path.with_name(path.name + ".partial")
    k = 2
    while os.path.lexists(partial) and replace_refusal(partial) is not None:
        partial = path.with_name(f"{path.name}.partial.{k}")
        k += 1
    if os.path.lexists(partial):
        shutil.rmtree(partial)
    return partial


@contextmanager
def output_folder(path: str | Path, force: bool = False, kind: str = "run") -> Iterator[Path]:
    """Yield a work folder that becomes ``path`` when the block succeeds.

    Before the block runs (so before any simulation): an existing ``path`` raises
    ``OutputExistsError`` unless ``force``, and with ``force`` unless it is a result folder
    this tool wrote and holds nothing else (``replace_refusal``). The work folder is
    ``.<name>.dualarm-tmp`` beside ``path``, locked for the whole block: a second writer of
    the same output is refused at its start (``OutputBusyError``), so concurrent runs never
    race at the final step. At the end the work folder is sealed (``versions.json`` lists
    every entry: the marker ``--force`` looks for) and renamed to ``path``; a replaced result
    is swapped out atomically where the file system allows, then deleted.

    If the block raises, the work folder is kept, sealed, as ``<name>.partial`` (an older
    ``.partial`` dualarm wrote is replaced) and a note naming it is added to the exception.
    """
    shown = Path(path)
    path = Path(os.path.abspath(shown))
    if path == path.parent:
        raise OutputExistsError(f"{shown}: cannot be an output folder (the file system root)")
    _check_length(path, shown)
    _check_target(path, shown, force)
    _check_parent(path.parent, shown)
    made = _make_parents(path.parent, shown)
    work = path.with_name(f".{path.name}{WORK_SUFFIX}")
    pfd = target_fd = fd = None
    try:
        pfd = _open_parent(path.parent, shown)
        target_fd = _hold_target(pfd, path.name, shown) if force else None
        fd = _reserve(work, shown, pfd)
    except BaseException:
        for d in (target_fd, pfd):
            if d is not None:
                _close(d)
        _remove_parents(made)
        raise
    try:
        try:
            # again: a writer may have finished meanwhile
            _check_target(path, shown, force, held=target_fd is not None)
            versions = provenance()
            _write_marker(work, kind, [], versions)
        except BaseException:
            _clear(fd)
            os.rmdir(work.name, dir_fd=pfd)
            _remove_parents(made)
            raise
        try:
            yield work
            _seal(work, kind, versions)
        except BaseException as err:
            try:
                _seal(work, kind, versions)
            except OSError:
                pass  # a full disk: the marker lists nothing, the folder is still kept
            try:
                os.fchmod(fd, _dir_mode())  # published for the user to read, like a result
                partial = _free_partial(path)
                _rename_own(pfd, fd, work.name, partial.name, shown)
            except OSError:
                partial = work
            if isinstance(err, OSError) and str(err.filename or "").startswith(f"{work}/"):
                err.filename = str(partial) + str(err.filename)[len(str(work)):]
            err.add_note(f"what was written is kept in {partial}")
            raise
        os.fchmod(fd, _dir_mode())  # built private (0o700), published readable
        _finish(pfd, fd, target_fd, work.name, path, shown, force)
    finally:
        for d in (fd, target_fd, pfd):
            if d is not None:
                _close(d)


PATH_SLACK = 64
"""Bytes an output's path must leave below the system's limit for what is written inside it
(``.NAME.dualarm-tmp/.log.npz.XXXXXXXX``, ``.partial.N``)."""


def _check_length(path: Path, shown: Path) -> None:
    """Refuse a path the system cannot hold (``ENAMETOOLONG``) before any folder is made:
    found only at its deepest parent, it would leave the others behind."""
    raw = os.fsencode(path)
    try:
        path_max = os.pathconf("/", "PC_PATH_MAX")
        name_max = os.pathconf("/", "PC_NAME_MAX")
    except (OSError, ValueError):
        path_max, name_max = 4096, 255
    longest = max(len(os.fsencode(part)) for part in path.parts)
    last = len(os.fsencode(path.name)) + len(WORK_SUFFIX) + 1
    if len(raw) + PATH_SLACK >= path_max or longest > name_max or last > name_max:
        raise OSError(errno.ENAMETOOLONG,
                      f"path too long ({len(raw)} bytes, a name of up to {max(longest, last)}; "
                      f"the system takes {path_max - PATH_SLACK} and {name_max} for an "
                      "output)", str(shown))


def _unsafe_folder(st: os.stat_result, owner: bool = True) -> str | None:
    """Why a folder with status ``st`` cannot hold a result safely: another user (not root)
    owns it (checked if ``owner``), or others may write into it without the sticky bit (they
    could rename the result or its work folder away and put their own in its place)."""
    if owner and st.st_uid not in (os.geteuid(), 0):
        return f"it belongs to another user (uid {st.st_uid})"
    if st.st_mode & stat.S_IWOTH and not st.st_mode & stat.S_ISVTX:
        return (f"others can write into it and it is not sticky (mode "
                f"{stat.S_IMODE(st.st_mode):o})")
    return None


def _open_parent(parent: Path, shown: Path) -> int:
    """The parent folder's descriptor, checked (``_unsafe_folder``; the folders above it
    only for others' write, as a shared project folder may belong to its admin): every later
    step of the transaction is relative to it."""
    try:
        pfd = os.open(parent, os.O_RDONLY | os.O_DIRECTORY | os.O_CLOEXEC)
    except OSError as err:
        raise OSError(err.errno, f"cannot open the folder {parent}: {err.strerror}",
                      str(shown)) from err
    try:
        why = _unsafe_folder(os.fstat(pfd))
        where = parent
        if why is None:
            try:  # the folder the descriptor is: where a link on the way led
                real = Path(os.readlink(f"/proc/self/fd/{pfd}"))
            except OSError:
                real = Path(os.path.realpath(parent))
            for above in real.parents:
                why = _unsafe_folder(os.stat(above), owner=False)
                if why is not None:
                    where = above
                    break
        if why is not None:
            shown_where = "its parent" if where == parent else f"the folder {where} above it"
            raise OutputExistsError(f"{shown}: will not write there: {shown_where} is not "
                                    f"safe to publish a result in ({why}); choose another "
                                    "--output")
    except BaseException:
        os.close(pfd)
        raise
    return pfd


def _hold_target(pfd: int, name: str, shown: Path) -> int | None:
    """Lock the existing result ``name`` that ``--force`` replaces, for the whole command:
    ``dualarm render`` (which takes the same lock) cannot write into it meanwhile, nor this
    command replace it under a render. None when there is nothing there yet."""
    try:
        tfd = _open_dir(Path(name), dir_fd=pfd)
    except FileNotFoundError:
        return None
    except OSError:
        return None  # not a folder: ``_check_target`` has said why
    if not _lock(tfd):
        _close(tfd)
        raise OutputBusyError(f"{shown}: another dualarm command is working in it now (it is "
                              "locked); wait for it to end, or choose another --output")
    _REPLACING.add(tfd)
    return tfd


def _same_entry(pfd: int, name: str, fd: int) -> bool:
    """Whether ``name`` in the folder ``pfd`` is still the folder open as ``fd``."""
    try:
        st = os.stat(name, dir_fd=pfd, follow_symlinks=False)
    except FileNotFoundError:
        return False
    here = os.fstat(fd)
    return (st.st_dev, st.st_ino) == (here.st_dev, here.st_ino)


def _rename_own(pfd: int, fd: int, src: str, dst: str, shown: Path) -> None:
    """Rename ``src`` to ``dst`` in ``pfd``, only if ``src`` is still this command's work
    folder (``fd``): a folder put in its place is never published."""
    if not _same_entry(pfd, src, fd):
        raise OutputExistsError(f"{shown}: its work folder {src} was replaced while the "
                                "command worked; nothing is published")
    os.rename(src, dst, src_dir_fd=pfd, dst_dir_fd=pfd)


def _finish(pfd: int, fd: int, target_fd: int | None, work: str, path: Path, shown: Path,
            force: bool) -> None:
    """Put the sealed work folder (``fd``, named ``work`` in the parent ``pfd``; held: the
    lock on it) at ``path``; ``target_fd``: the replaced result, locked since the start."""
    name = path.name
    if not _same_entry(pfd, work, fd):
        raise OutputExistsError(f"{shown}: its work folder {work} was replaced while the "
                                "command worked; nothing is published")
    try:
        os.stat(name, dir_fd=pfd, follow_symlinks=False)
    except FileNotFoundError:
        os.rename(work, name, src_dir_fd=pfd, dst_dir_fd=pfd)
        return
    why = "output exists" if not force else replace_refusal(path)
    if why is not None:  # created meanwhile by something other than dualarm
        partial = _free_partial(path)
        _rename_own(pfd, fd, work, partial.name, shown)
        raise OutputExistsError(f"{shown}: appeared while this run worked and is not "
                                f"replaced ({why}); this result is in {partial}")
    if target_fd is not None and _same_entry(pfd, name, target_fd):
        old_fd, opened = target_fd, False
    else:
        old_fd, opened = _open_dir(Path(name), dir_fd=pfd), True
    try:
        # Lock the old result too: after the swap it sits at the work name, and no other
        # writer may take that over while it is being deleted; a command working in it wins.
        if opened and not _lock(old_fd):
            partial = _free_partial(path)
            _rename_own(pfd, fd, work, partial.name, shown)
            raise OutputBusyError(f"{shown}: another dualarm command is working in it now; "
                                  f"it is not replaced, and this result is in {partial}")
        if _exchange(work, name, pfd):
            _clear(old_fd)
            os.rmdir(work, dir_fd=pfd)
            return
        # A fresh name: an existing ``.NAME.dualarm-old`` may be anyone's (a shared /tmp).
        old = Path(tempfile.mkdtemp(prefix=f".{name}.dualarm-old.", dir=path.parent))
        os.rename(name, old.name, src_dir_fd=pfd, dst_dir_fd=pfd)  # onto the empty folder
        os.rename(work, name, src_dir_fd=pfd, dst_dir_fd=pfd)
        _clear(old_fd)
        os.rmdir(old.name, dir_fd=pfd)
    finally:
        if opened:
            _close(old_fd)


# ------------------------------------------------------------ folders commands work in


@dataclasses.dataclass
class _Held:
    fd: int
    thread: int
    path: Path


_HELD: dict[tuple[int, int], _Held] = {}
"""Folders this process has claimed (``claim_folder``), by (device, inode)."""
_HELD_GUARD = threading.Lock()


def _is_tool_entry(folder: Path, name: str, recorded: set[str]) -> bool:
    """Whether the top-level entry ``name`` of a claimed folder is something dualarm wrote:
    listed in the marker; a folder with a marker of its own (a run, a ``.partial``, a study's
    ``runs/``) or a run's work folder (``.NAME.dualarm-tmp``, checked again by the run that
    takes it over), this user's; or the temporary file of an atomic write of a listed file
    that was killed."""
    if name in recorded or name + "/" in recorded:
        return True
    try:
        st = os.lstat(folder / name)
    except FileNotFoundError:
        return True  # gone meanwhile: nothing to lose
    if st.st_uid != os.geteuid():
        return False
    if stat.S_ISDIR(st.st_mode):
        if name.startswith(".") and (name.endswith(WORK_SUFFIX) or ".dualarm-old" in name):
            return True
        return read_marker(folder / name) is not None
    return stat.S_ISREG(st.st_mode) and any(name.startswith(f".{r}.") for r in recorded)


def _names_refusal(folder: Path, names: Iterable[str], recorded: set[str]) -> str | None:
    """Why one of ``names`` (top-level entries a command will write, folders with a trailing
    ``/``) must not be written in ``folder``: it exists and the marker does not list it, or
    it is not the kind of entry the command writes."""
    for name in names:
        bare = name.rstrip("/")
        try:
            st = os.lstat(folder / bare)
        except FileNotFoundError:
            continue
        if name not in recorded:
            return (f"it holds {bare}, which dualarm did not write ({MARKER_FILE} does not "
                    "list it) and which this command would replace")
        want = stat.S_ISDIR if name.endswith("/") else stat.S_ISREG
        if not want(st.st_mode) or st.st_uid != os.geteuid():
            return f"its {bare} is a {_kind_of(st.st_mode)} or not this user's"
    return None


def _claim_refusal(folder: Path, kind: str | None, names: Iterable[str],
                   whole: bool) -> str | None:
    """Why a command of ``kind`` must not write ``names`` into the existing ``folder`` (None:
    it may). ``whole``: the command works in the whole folder (a sweep resuming), so nothing
    in it may be foreign."""
    marker = read_marker(folder)
    if marker is None:
        return (f"it has no {MARKER_FILE} with the '{MARKER_KEY}' key that dualarm writes "
                "into every folder it makes, so dualarm did not make it")
    if kind is not None and marker.get("kind") != kind:
        return f"it holds a dualarm {marker.get('kind')} output, not a {kind}"
    recorded = set(marker["files"])
    if whole:
        foreign = [n for n in sorted(os.listdir(folder))
                   if not _is_tool_entry(folder, n, recorded)]
        if foreign:
            more = f" (and {len(foreign) - 1} more)" if len(foreign) > 1 else ""
            return f"it holds {foreign[0]}{more}, which dualarm did not write"
    return _names_refusal(folder, names, recorded)


def _refuse(shown: Path, why: str) -> OutputExistsError:
    return OutputExistsError(f"{shown}: will not write into it: {why}; move it away, or "
                             "choose another --output")


def claim_names(folder: str | Path, names: Iterable[str], kind: str | None = None) -> None:
    """Check that ``names`` may be written into the finished result ``folder`` and list them
    in its marker (before they are written: a command killed halfway leaves nothing the next
    one would call foreign). ``dualarm render``'s pictures, one atomic write's file.

    Raises ``OutputExistsError`` unless ``folder`` is a real folder (not a link) of this user,
    marked by dualarm (of ``kind`` if given), and each name is absent or a file it lists.
    """
    folder = Path(folder)
    names = list(names)
    try:
        st = os.lstat(folder)
    except FileNotFoundError as err:
        raise FileNotFoundError(errno.ENOENT, "no such folder", str(folder)) from err
    if not stat.S_ISDIR(st.st_mode):
        raise _refuse(folder, f"it is a {_kind_of(st.st_mode)}, not a folder dualarm made")
    why = _not_mine(st, private=False) or _claim_refusal(folder, kind, names, whole=False)
    if why is not None:
        raise _refuse(folder, why)
    record_in_marker(folder, names)


def guarded_write(folder: str | Path, name: str, data: bytes | str | None = None,
                  writer: Callable | None = None) -> Path:
    """Write ``folder/name`` atomically (``write_bytes_atomic``), only into a folder dualarm
    made and never over a file it did not write (``claim_names``); the path written."""
    claim_names(folder, [name])
    path = Path(folder) / name
    write_bytes_atomic(path, data.encode("utf-8") if isinstance(data, str) else data, writer)
    return path


def _remove_if_empty_result(folder: Path, fd: int, rmdir: bool) -> None:
    """Empty ``folder`` (made, or found empty, by this command), and remove it if ``rmdir``,
    when it holds nothing but files its marker lists: the command failed before any result
    was written (an unreachable scheduler), and exit 2 promises that nothing is left."""
    marker = read_marker(folder)
    names = os.listdir(fd)
    if marker is None:  # refused before the marker was written
        if not names and rmdir:
            os.rmdir(folder)
        return
    recorded = set(marker["files"])
    for name in names:
        st = os.lstat(name, dir_fd=fd)
        if name not in recorded or not stat.S_ISREG(st.st_mode):
            return  # a result (a run's folder) or something else: kept
    for name in names:
        os.unlink(name, dir_fd=fd)
    if rmdir:
        os.rmdir(folder)


def _make_parents(parent: Path, shown: Path) -> list[Path]:
    """Create the missing folders up to ``parent``; the ones made, deepest first."""
    made = []
    p = parent
    while not os.path.lexists(p):
        made.append(p)
        p = p.parent
    try:
        for p in reversed(made):
            os.mkdir(p, _dir_mode())
    except FileExistsError:
        pass
    except OSError as err:
        raise OSError(err.errno, f"cannot create the folder {p}: {err.strerror}",
                      str(shown)) from err
    return made


def make_folders(folder: str | Path) -> list[Path]:
    """Create ``folder`` and its missing parents as the output transaction does (the umask,
    less others' write; a path the system cannot hold refused first): for the folder of a
    single-file output (``dualarm graph``) or a cache. The folders made, deepest first."""
    folder = Path(os.path.abspath(folder))
    _check_length(folder, folder)
    _check_parent(folder, folder)
    return _make_parents(folder, folder)


def _remove_parents(made: list[Path]) -> None:
    for p in made:
        try:
            os.rmdir(p)
        except OSError:
            return  # not empty (someone else's now) or gone


@contextmanager
def claim_folder(path: str | Path, kind: str, names: Iterable[str] = ()) -> Iterator[Path]:
    """Work in the folder ``path`` (a sweep, a study, ``dualarm reproduce``), locked.

    A missing folder is created (with the marker ``versions.json`` of ``kind``), an empty one
    is taken. An existing one is used (a resumed command, or ``--force``, which reruns into
    it) only if it is a real folder (not a link), this user's, not writable by others,
    marked of the same ``kind`` and holding nothing dualarm did not write
    (``_is_tool_entry``), and if each of ``names`` (the top-level files this command will
    write: ``summary.csv``, ``RESULTS.md``, ...; folders with a trailing ``/``) is absent or
    listed in the marker. Otherwise ``OutputExistsError``, before any work. ``names`` are
    then listed in the marker, so the next command may replace them.

    The folder is locked (``flock`` on its descriptor) for the block: another command on it is
    refused at its start (``OutputBusyError``). A claim of a folder this thread already holds
    (``dualarm reproduce`` calling the runner) shares the lock. If the block raises and the
    claim created the folder, the folder is removed again when it holds no result yet
    (``_remove_if_empty_result``).
    """
    shown = Path(path)
    path = Path(os.path.abspath(shown))
    names = list(names)
    if path == path.parent:
        raise OutputExistsError(f"{shown}: cannot be an output folder (the file system root)")
    _check_length(path, shown)
    _check_parent(path.parent, shown)
    made = _make_parents(path.parent, shown)
    try:
        os.close(_open_parent(path.parent, shown))
        os.mkdir(path, _dir_mode())
        created = True
    except FileExistsError:
        created = False
    except OutputExistsError:
        _remove_parents(made)
        raise
    except OSError as err:
        _remove_parents(made)
        raise OSError(err.errno, f"cannot create {shown}: {err.strerror}", str(shown)) from err
    try:
        fd = _open_dir(path)
    except OSError as err:
        st = os.lstat(path)
        if stat.S_ISDIR(st.st_mode):  # a real folder that cannot be opened (permissions)
            raise OSError(err.errno, f"cannot open the folder: {err.strerror}",
                          str(shown)) from err
        raise _refuse(shown, f"it is a {_kind_of(st.st_mode)}, not a folder") from err
    st = os.fstat(fd)
    key = (st.st_dev, st.st_ino)
    with _HELD_GUARD:
        held = _HELD.get(key)
    if held is not None and held.thread == threading.get_ident():
        os.close(fd)  # nested: the outer claim holds the lock
        why = _claim_refusal(path, None, names, whole=False)
        if why is not None:
            raise _refuse(shown, why)
        record_in_marker(path, names)
        yield path
        return
    try:
        why = _not_mine(st, private=False)
        if why is not None:
            raise _refuse(shown, why)
        if not _lock(fd):
            raise OutputBusyError(f"{shown}: another dualarm command is working in it now "
                                  "(it is locked); wait for it to end, or choose another "
                                  "--output")
        fresh = created or not os.listdir(fd)
        if fresh:
            _write_marker(path, kind, [MARKER_FILE], provenance())
        else:
            why = _claim_refusal(path, kind, names, whole=True)
            if why is not None:
                raise _refuse(shown, why)
        record_in_marker(path, names)
    except BaseException:
        if created:  # (a refusal of an existing folder leaves it as it was)
            _remove_if_empty_result(path, fd, rmdir=True)
            _remove_parents(made)
        _close(fd)
        raise
    with _HELD_GUARD:
        _HELD[key] = _Held(fd, threading.get_ident(), path)
    try:
        yield path
    except BaseException:
        if fresh:
            try:
                _remove_if_empty_result(path, fd, rmdir=created)
                if created:
                    _remove_parents(made)
            except OSError:
                pass  # the error that got here is the one to report
        raise
    finally:
        with _HELD_GUARD:
            _HELD.pop(key, None)
        _close(fd)


# ------------------------------------------------------- single files that mark themselves

OWN_FILE_HEAD = 1 << 20
"""How much of an existing file ``own_file_refusal`` reads to recognise it."""


NOT_RECOGNISED = "dualarm did not write it"
"""``own_file_refusal``'s reason when ``recognise`` says no (callers may word it better)."""


def own_file_refusal(path: str | Path, recognise: Callable[[bytes], bool],
                     limit: int = OWN_FILE_HEAD) -> str | None:
    """Why the single-file output ``path`` must not be replaced (None: it is absent, or a
    regular file of this user whose first ``limit`` bytes ``recognise`` says dualarm wrote:
    ``dualarm graph``'s header comment, ``bench.json``'s marker key, a ``--docs`` copy's
    hash). The file is opened without following a link."""
    path = Path(path)
    try:
        st = os.lstat(path)
    except FileNotFoundError:
        return None
    if not stat.S_ISREG(st.st_mode):
        return f"it is a {_kind_of(st.st_mode)}"
    if st.st_uid != os.geteuid():
        return f"it belongs to another user (uid {st.st_uid})"
    try:
        fd = os.open(path, os.O_RDONLY | os.O_NOFOLLOW | os.O_NONBLOCK | os.O_CLOEXEC)
    except OSError as err:
        return f"it cannot be read ({err.strerror})"
    with os.fdopen(fd, "rb") as f:
        head = f.read(limit)
    if not recognise(head):
        return NOT_RECOGNISED
    return None


def check_own_file(path: str | Path, recognise: Callable[[bytes], bool]) -> None:
    """Raise ``OutputExistsError`` if ``own_file_refusal`` refuses ``path``."""
    why = own_file_refusal(path, recognise)
    if why is not None:
        raise OutputExistsError(f"{path}: will not replace it: {why}; move it away, or "
                                "choose another --output")


def replace_own_file(path: str | Path, data: bytes | str,
                     recognise: Callable[[bytes], bool]) -> None:
    """Write ``path`` atomically, unless it exists and ``check_own_file`` refuses it."""
    check_own_file(path, recognise)
    write_bytes_atomic(path, data.encode("utf-8") if isinstance(data, str) else data)


def _create_mode() -> int:
    """0o666 less the umask: what ``open()`` would give (mkstemp makes 0o600 files), but
    never writable by others."""
    return 0o666 & ~_umask() & ~stat.S_IWOTH


def write_text_atomic(path: str | Path, text: str) -> None:
    """Write ``text`` (UTF-8) to a temporary file in the same folder, then rename it into
    place; the temporary file is removed if writing fails (a full disk)."""
    write_bytes_atomic(path, text.encode("utf-8"))


def write_bytes_atomic(path: str | Path, data: bytes | None = None, writer=None) -> None:
    """Write ``data`` (or call ``writer(file)``) into a temporary file, then rename it."""
    path = Path(path)
    try:
        fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", dir=path.parent)
    except OSError as err:  # name the file the user asked for, not the temporary one
        raise OSError(err.errno, err.strerror, str(path)) from err
    try:
        with os.fdopen(fd, "wb") as f:
            if writer is not None:
                writer(f)
            else:
                f.write(data)
        os.chmod(tmp, _create_mode())
        os.replace(tmp, path)
    except BaseException as err:
        try:
            os.unlink(tmp)
        except OSError:
            pass
        if isinstance(err, OSError) and err.strerror and err.filename in (None, tmp):
            raise OSError(err.errno, err.strerror, str(path)) from err
        raise


def save_logs(path: str | Path, arrays: dict[str, np.ndarray]) -> None:
    """Save log arrays as an uncompressed npz (atomic)."""
    write_bytes_atomic(path, writer=lambda f: np.savez(f, **arrays))


def json_bytes(data: dict) -> bytes:
    """``data`` as the indented, key-sorted JSON every file of the tool is written in."""
    return (json.dumps(data, indent=2, sort_keys=True) + "\n").encode("utf-8")


def save_json(path: str | Path, data: dict) -> None:
    """Write ``data`` as indented JSON (atomic)."""
    write_bytes_atomic(path, json_bytes(data))
