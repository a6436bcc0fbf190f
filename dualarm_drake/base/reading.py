"""Bounded reading of every file and text the tool reads (``MAX_*``, ``read_text_limited``).

Every file and text the tool reads is bounded here, before it is parsed: a careless or
hostile input (a 10 MB file, /dev/zero, a FIFO, an alias bomb) ends in one line, exit 2.
"""

from __future__ import annotations

import json
import os
import stat
from collections.abc import Iterable
from pathlib import Path

import numpy as np

MAX_TEXT_BYTES = 1_000_000
"""YAML and JSON text: scenario files, ``--scenario_text``, studies files, a run folder's
``scenario.yaml`` and ``metrics.json`` (each a few kB; PyYAML is pure Python and slow, so a
bigger bound only makes a wrong file slower to refuse: its measured rate is in
docs/validation.md, "Input limits")."""
MAX_SUMMARY_BYTES = 100_000_000
"""``summary.json`` / ``study.json``: grow with the runs (under 1 kB a row: 100 000+ runs)."""
MAX_LOG_BYTES = 8_000_000_000
"""``log.npz``, unpacked (about 0.7 kB a sample: hours of simulated time at 1 kHz)."""
MAX_NUMBER_CHARS = 100
"""Characters of one number in YAML (``--scenario_text``, ``--set``, a scenario file): a
double has 17 significant digits, so 100 characters hold any number worth writing; Python
refuses to parse an integer of over 4300 digits, and its parse time grows with the square."""
MAX_YAML_DEPTH = 100
"""Nesting of a YAML document (a scenario nests 5 deep)."""
MAX_YAML_NODES = 20_000
"""Values of a YAML document with every alias expanded (a resolved scenario has ~500, the
paper's biggest scenario file ~900; PyYAML composes 5 000 to 10 000 a second)."""


class InputFileError(OSError, ValueError):
    """A file or text the tool reads is missing, not a regular file, too big, not UTF-8
    or damaged; the message is one line naming it. An OSError, so the CLI exits 2."""


def _size_text(n: int) -> str:
    for unit, scale in (("GB", 1e9), ("MB", 1e6), ("kB", 1e3)):
        if n >= scale:
            return f"{n / scale:g} {unit}"
    return f"{n} bytes"


def check_regular_file(path: str | Path, what: str = "file") -> os.stat_result:
    """``os.stat`` of ``path`` (symbolic links followed), refusing what is not a regular file
    (a folder, a FIFO, /dev/zero) before anything opens it: a FIFO blocks ``open``, a device
    never ends. InputFileError naming ``path``."""
    try:
        st = os.stat(path)
    except OSError as err:
        raise InputFileError(f"{path}: cannot read: {err.strerror}") from err
    if stat.S_ISDIR(st.st_mode):
        raise InputFileError(f"{path}: is a folder, not a {what}")
    if not stat.S_ISREG(st.st_mode):
        kind = ("a FIFO (named pipe)" if stat.S_ISFIFO(st.st_mode) else "a device"
                if stat.S_ISCHR(st.st_mode) or stat.S_ISBLK(st.st_mode) else "a special file")
        raise InputFileError(f"{path}: is {kind}, not a regular file: give a {what}")
    return st


def decode_utf8(data: bytes, label: str) -> str:
    """``data`` as UTF-8; InputFileError naming ``label``, the line and the byte offset."""
    try:
        return data.decode("utf-8")
    except UnicodeDecodeError as err:
        line = data[: err.start].count(b"\n") + 1
        raise InputFileError(f"{label}: is not UTF-8 text (byte 0x{data[err.start]:02x} at "
                             f"line {line}, offset {err.start})") from err


def read_text_limited(path: str | Path, limit: int = MAX_TEXT_BYTES,
                      what: str = "file") -> str:
    """The UTF-8 text of the regular file ``path``, at most ``limit`` bytes.

    Refused with a one-line InputFileError naming ``path``: a missing or unreadable file, a
    folder, a FIFO or device (never opened), a file over ``limit`` (at most ``limit + 1``
    bytes are read, whatever its size says), text that is not UTF-8 (the byte's offset).
    ``what`` names what was expected (``"scenario file"``).
    """
    check_regular_file(path, what)
    try:
        # O_NONBLOCK: were the file swapped for a FIFO since the check, open must not block.
        fd = os.open(path, os.O_RDONLY | os.O_NONBLOCK)
        with os.fdopen(fd, "rb") as f:
            if not stat.S_ISREG(os.fstat(f.fileno()).st_mode):
                raise InputFileError(f"{path}: is not a regular file: give a {what}")
            data = f.read(limit + 1)
    except InputFileError:
        raise
    except OSError as err:
        raise InputFileError(f"{path}: cannot read: {err.strerror}") from err
    if len(data) > limit:
        raise InputFileError(f"{path}: is over {_size_text(limit)}, not a {what}")
    return decode_utf8(data, str(path))


def check_text_size(text: str, label: str, limit: int = MAX_TEXT_BYTES) -> None:
    """Refuse a text (``--scenario_text``, a YAML field) of over ``limit`` bytes."""
    if len(text) > limit or len(text.encode("utf-8", "surrogatepass")) > limit:
        raise InputFileError(f"{label}: is over {_size_text(limit)} of text (a scenario is a "
                             "few kB)")


def read_json_limited(path: str | Path, limit: int = MAX_TEXT_BYTES,
                      what: str = "JSON file") -> object:
    """``json.loads`` of ``read_text_limited(path, limit, what)``; bad JSON (deep nesting
    too) is a one-line InputFileError naming ``path``."""
    text = read_text_limited(path, limit, what)
    try:
        return json.loads(text)
    except RecursionError as err:
        raise InputFileError(f"{path}: damaged {what}: nested too deeply") from err
    except ValueError as err:
        raise InputFileError(f"{path}: damaged {what}: not JSON ({err})") from err


def read_logs(path: str | Path, keys: Iterable[str] | None = None) -> dict[str, np.ndarray]:
    """The arrays of a ``log.npz`` (only ``keys`` of them, those present, if given), checked:
    a regular file, a zip archive whose members are plain numeric arrays (no pickles)
    unpacking to at most ``MAX_LOG_BYTES``; a truncated or damaged one is a one-line
    InputFileError naming ``path``."""
    import zipfile

    check_regular_file(path, "log file")
    damaged = f"{path}: damaged log (not an npz archive dualarm wrote"
    try:
        with zipfile.ZipFile(path) as archive:
            infos = archive.infolist()
    except (zipfile.BadZipFile, OSError, ValueError, EOFError) as err:
        raise InputFileError(f"{damaged}: {err})") from err
    unpacked = sum(info.file_size for info in infos)
    if unpacked > MAX_LOG_BYTES:
        raise InputFileError(f"{path}: unpacks to over {_size_text(MAX_LOG_BYTES)}, not a "
                             "log dualarm wrote")
    try:
        with np.load(path, allow_pickle=False) as data:
            wanted = data.files if keys is None else [k for k in keys if k in data.files]
            return {k: data[k] for k in wanted}
    except Exception as err:  # numpy raises Value/OS/EOF/zip/KeyErrors on a damaged member
        detail = " ".join(str(err).split())[:200] or type(err).__name__
        raise InputFileError(f"{damaged}: {detail})") from err


def load_logs(path: str | Path) -> dict[str, np.ndarray]:
    """Load the arrays of a ``log.npz``."""
    with np.load(path) as data:
        return {k: data[k] for k in data.files}
