"""LCM URLs and channel names, checked before any LCM object is made (docs/lcm.md, "Faults").

LCM itself reports a bad URL by printing a line and handing back a bus that never delivers a
message (the programs then wait out ``lcm.startup_timeout_s``), and its ``file://`` provider
writes (or truncates) whatever file the URL names, outside every output guard. So a URL is
taken only in the forms below, and everything else is one ``ScenarioError`` naming the field:

- empty: LCM's default, ``udpm://239.255.76.67:7667?ttl=0``;
- ``udpm://ADDR:PORT`` and ``mpudpm://ADDR:PORT`` with ADDR an IPv4 multicast address
  (224.0.0.0/4), PORT 1..65535 and the options ``ttl`` (0..255) and ``recv_buf_size``;
- ``tcpq://HOST:PORT``: a TCP server, which must accept a connection within
  ``TCPQ_CONNECT_S`` (``probe_lcm_url``, called by the LCM programs only);
- ``memq://``: in-process only (the tests).

``file://`` (an LCM log) is refused: the programs write their logs into their own output
folders (``log.npz``), and ``lcm-logger`` records a bus if a raw LCM log is wanted.
"""

from __future__ import annotations

import ipaddress
import re
import socket
import threading
import urllib.parse

from dualarm_drake.scenario.schema import ScenarioError

LCM_MAX_CHANNEL_NAME = 63
"""LCM's ``LCM_MAX_CHANNEL_NAME_LENGTH`` (lcm.h): a longer name is dropped on every publish."""

CHANNEL_CHARS = re.compile(r"[A-Za-z0-9_./-]*")
"""The characters a channel name (and a bus's ``channel_suffix``) may hold: LCM subscribes by
regular expression, so a name holding regex syntax would match other channels than itself."""

MULTICAST = ipaddress.ip_network("224.0.0.0/4")
UDP_OPTIONS = {"ttl": (0, 255), "recv_buf_size": (1, 1 << 31)}
"""The options LCM's udpm and mpudpm providers take, with their ranges."""
TCPQ_CONNECT_S = 3.0
"""How long ``probe_lcm_url`` waits for a ``tcpq://`` server to accept a connection [s]."""


def _port(text: str) -> str | None:
    if not text.isdigit() or not 1 <= int(text) <= 65535:
        return f"the port must be a whole number in 1..65535, got {text!r}"
    return None


def _host_port(netloc: str) -> tuple[str, str] | str:
    """(host, port) of ``HOST:PORT``, or the problem."""
    host, sep, port = netloc.rpartition(":")
    if not sep or not host:
        return f"needs HOST:PORT, got {netloc!r}"
    problem = _port(port)
    return problem if problem is not None else (host, port)


def lcm_url_problem(url: str) -> str | None:
    """Why LCM must not be given ``url`` (None: it is one of the module's forms)."""
    if url == "":
        return None
    if not url.isprintable() or any(c.isspace() for c in url):
        return f"{url!r} holds spaces or control characters"
    scheme, sep, rest = url.partition("://")
    if not sep:
        return f"{url!r} is not PROVIDER://ADDRESS (udpm, mpudpm, tcpq or memq)"
    if scheme == "file":
        return ("file:// (an LCM log file) is refused: it would write a file outside the "
                "output folder; record the bus with lcm-logger instead")
    if scheme == "memq":
        return None if rest == "" else f"memq:// takes no address or options, got {url!r}"
    netloc, _, query = rest.partition("?")
    if scheme == "tcpq":
        if query:
            return f"tcpq:// takes no options, got {query!r}"
        hp = _host_port(netloc)
        return hp if isinstance(hp, str) else None
    if scheme not in ("udpm", "mpudpm"):
        return (f"unknown LCM provider {scheme!r} (udpm, mpudpm, tcpq or memq; file:// is "
                "refused)")
    hp = _host_port(netloc)
    if isinstance(hp, str):
        return hp
    try:
        addr = ipaddress.IPv4Address(hp[0])
    except ValueError:
        return f"{hp[0]!r} is not an IPv4 address"
    if addr not in MULTICAST:
        return f"{addr} is not a multicast address (224.0.0.0/4)"
    for key, values in urllib.parse.parse_qs(query, keep_blank_values=True).items():
        if key not in UDP_OPTIONS:
            return f"unknown {scheme} option {key!r} (options: {', '.join(UDP_OPTIONS)})"
        lo, hi = UDP_OPTIONS[key]
        if len(values) != 1 or not values[0].isdigit() or not lo <= int(values[0]) <= hi:
            return f"option {key} must be one whole number in {lo}..{hi}, got {values}"
    if query and not urllib.parse.parse_qs(query, keep_blank_values=True):
        return f"options must be key=value, got {query!r}"
    return None


def check_lcm_url(url: str, field: str) -> None:
    """Raise a ``ScenarioError`` naming ``field`` if ``lcm_url_problem`` refuses ``url``."""
    problem = lcm_url_problem(url)
    if problem is not None:
        raise ScenarioError(f"{field}: {problem}")


def channel_problem(name: str, suffix: str = "") -> str | None:
    """Why ``name`` + ``suffix`` is not a usable channel (None: it is)."""
    full = name + suffix
    if not name:
        return "must not be empty"
    if not CHANNEL_CHARS.fullmatch(full):
        return (f"{full!r} holds characters other than letters, digits and _ . / - (LCM "
                "subscribes by regular expression)")
    if len(full) > LCM_MAX_CHANNEL_NAME:
        return (f"{full[:20]!r}... is {len(full)} characters with the bus's channel_suffix, "
                f"more than LCM's {LCM_MAX_CHANNEL_NAME}")
    return None


def probe_lcm_url(url: str, field: str, timeout_s: float = TCPQ_CONNECT_S) -> None:
    """For ``tcpq://HOST:PORT``: raise a ``ScenarioError`` naming ``field`` unless the server
    accepts a TCP connection within ``timeout_s`` (name look-up included). Other providers
    need no peer to open."""
    check_lcm_url(url, field)
    if not url.startswith("tcpq://"):
        return
    host, port = _host_port(url.removeprefix("tcpq://"))
    outcome: list[BaseException | None] = []

    def connect() -> None:
        try:
            socket.create_connection((host.strip("[]"), int(port)), timeout=timeout_s).close()
            outcome.append(None)
        except (OSError, UnicodeError) as err:
            outcome.append(err)

    # A name look-up cannot be given a timeout: it runs in a thread that is waited for.
    thread = threading.Thread(target=connect, daemon=True)
    thread.start()
    thread.join(timeout_s + 0.5)
    if not outcome:
        raise ScenarioError(f"{field}: no answer from {host}:{port} within {timeout_s:g} s")
    if outcome[0] is not None:
        err = outcome[0]
        why = getattr(err, "strerror", None) or str(err) or type(err).__name__
        raise ScenarioError(f"{field}: cannot reach the tcpq server {host}:{port} ({why})")
