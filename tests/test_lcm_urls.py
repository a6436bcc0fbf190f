"""Every LCM URL and channel name is checked before anything is opened or written
(``scenario.lcm_urls``, docs/lcm.md "Faults"): one line naming the field, exit 2, within a few
seconds, nothing written, and a ``file://`` URL never touches the file it names.

The cases run in one process inside a network namespace of the test's own (``unshare -n``,
as tests/test_lcm.py): nothing leaves the machine, and ``tcpq://127.0.0.1:PORT`` has no
server there.
"""

from __future__ import annotations

import json
import subprocess
import sys
import textwrap

import pytest

from tests.conftest import ROOT
from tests.test_lcm import NETNS, needs_netns

CIRCLE = ROOT / "diagrams/circle_transport.yaml"
STARTUP_S = 6.0
"""The programs' ``lcm.startup_timeout_s`` in these cases: a refusal must come well before a
program would give up waiting for its peer."""

DRIVER = textwrap.dedent("""
    # Each case in this process: dualarm's main, its exit code, stderr and wall time.
    import contextlib, io, json, sys, time
    from dualarm_drake.app import cli
    import dualarm_drake.simulation.lcm_programs  # noqa: F401 (pydrake loaded once, first)
    out = []
    for argv in json.loads(sys.argv[1]):
        err = io.StringIO()
        t0 = time.monotonic()
        with contextlib.redirect_stderr(err), contextlib.redirect_stdout(io.StringIO()):
            try:
                code = cli.main(argv)
            except SystemExit as e:
                code = e.code
        out.append([code, err.getvalue(), time.monotonic() - t0])
    print(json.dumps(out))
""")

LONG = "C" * 100  # LCM takes 63 characters
CASES = [  # (program, --lcm_url or None, scenario text, the field the line must name)
    ("station", "file://{notes}?mode=w", "{}", "--lcm_url"),
    ("control", "file://{notes}?mode=w", "{}", "--lcm_url"),
    ("station", None, "{lcm: {lcm_buses: {default: {lcm_url: 'file://{notes}?mode=w'}}}}",
     "lcm.lcm_buses.default.lcm_url"),
    ("control", None, "{lcm: {lcm_buses: {lab: {lcm_url: 'file://{notes}?mode=w'}}}}",
     "lcm.lcm_buses.lab.lcm_url"),
    ("station", "udpm://239.255.76.67:99999", "{}", "--lcm_url"),
    ("station", "udpm://999.1.1.1:7667", "{}", "--lcm_url"),
    ("control", "udpm://10.1.2.3:7667", "{}", "--lcm_url"),
    ("station", "bogus://x", "{}", "--lcm_url"),
    ("control", "tcpq://127.0.0.1:7700", "{}", "--lcm_url"),
    ("station", None, "{lcm: {lcm_buses: {default: {lcm_url: 'tcpq://127.0.0.1:7701'}}}}",
     "lcm.lcm_buses.default.lcm_url"),
    ("station", None, "{lcm: {status_channel: ''}}", "lcm.status_channel"),
    ("control", None, "{lcm: {command_channel: " + LONG + "}}", "lcm.command_channel"),
    ("station", None, "{lcm: {wrench_channels: [FT_A, 'FT B']}}", "lcm.wrench_channels[1]"),
    ("control", None, "{lcm: {object_pose_channel: 'POSE.*'}}", "lcm.object_pose_channel"),
]


@needs_netns
def test_bad_lcm_urls_and_channels_are_one_line_exit_2_and_write_nothing(tmp_path):
    notes = tmp_path / "notes.txt"
    notes.write_text("the user's notes\n")
    argvs, outs = [], []
    for k, (program, url, text, _) in enumerate(CASES):
        out = tmp_path / f"out{k}"
        outs.append(out)
        text = text.replace("{notes}", str(notes))
        # Every case also waits at most STARTUP_S for a peer, so a URL that is not refused
        # fails the case in seconds instead of a minute.
        limit = f"startup_timeout_s: {STARTUP_S:g}"
        text = "{lcm: {" + limit + "}}" if text == "{}" else text[:-2] + f", {limit}}}}}"
        argv = [program, "--scenario_file", str(CIRCLE), "--scenario_name", "msmic_tanh",
                "--scenario_text", text, "--output", str(out)]
        if url is not None:
            argv += ["--lcm_url", url.replace("{notes}", str(notes))]
        argvs.append(argv)
    res = subprocess.run(["unshare", "-n", sys.executable, "-c", NETNS, sys.executable,
                          "-c", DRIVER, json.dumps(argvs)], capture_output=True, text=True,
                         timeout=600, cwd=tmp_path)
    assert res.returncode == 0, res.stderr[-3000:]
    results = json.loads(res.stdout.strip().splitlines()[-1])
    for (program, url, text, field), out, (code, err, wall) in zip(CASES, outs, results,
                                                                     strict=True):
        case = (program, url, text[:80])
        lines = err.strip().splitlines()
        assert code == 2, (case, err[-800:])
        assert len(lines) == 1 and f"{field}:" in lines[0], (case, err[-800:])
        assert not out.exists() and not list(tmp_path.glob(f"*{out.name}.*")), case
        assert wall < STARTUP_S, (case, wall)  # refused, not timed out waiting for a peer
    assert notes.read_text() == "the user's notes\n"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["notes.txt"]


@pytest.mark.parametrize("url", ["", "memq://", "udpm://239.255.76.67:7667?ttl=0",
                                 "udpm://239.255.76.67:7667?ttl=1&recv_buf_size=2097152",
                                 "mpudpm://239.255.76.67:7667", "tcpq://localhost:7700"])
def test_the_urls_lcm_documents_are_accepted(url):
    from dualarm_drake.scenario.lcm_urls import lcm_url_problem

    assert lcm_url_problem(url) is None


@pytest.mark.parametrize("url, why", [
    ("file:///tmp/x.log", "file://"), ("FILE:///tmp/x", "unknown LCM provider"),
    ("udpm://239.255.76.67:0", "port"), ("udpm://239.255.76.67", "HOST:PORT"),
    ("udpm://239.255.76.67:7667?ttl=300", "ttl"), ("udpm://239.255.76.67:7667?x=1", "'x'"),
    ("udpm://224.0.0.1:7667?ttl", "ttl"), ("memq://x", "memq"),
    ("tcpq://host:7700?mode=w", "options"), ("udpm://239.255.76.67:7667 ", "spaces"),
])
def test_each_bad_url_says_what_is_wrong(url, why):
    from dualarm_drake.scenario.lcm_urls import lcm_url_problem

    problem = lcm_url_problem(url)
    assert problem is not None and why in problem, problem


def test_channel_names_are_bounded_by_lcms_limit_with_the_suffix():
    from dualarm_drake.scenario.lcm_urls import LCM_MAX_CHANNEL_NAME, channel_problem

    assert channel_problem("C" * LCM_MAX_CHANNEL_NAME) is None
    assert "more than LCM's 63" in channel_problem("C" * (LCM_MAX_CHANNEL_NAME - 1), "_S")
    assert channel_problem("IIWA_STATUS", "_LAB/2") is None
