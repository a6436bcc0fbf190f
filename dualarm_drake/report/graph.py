"""Graphviz export of a scenario's diagram (``dualarm graph``)."""

from __future__ import annotations

import re
import shutil
import subprocess
from pathlib import Path

from pydrake.systems.framework import Diagram

from dualarm_drake.base import results

_ID = re.compile(r"\b(_|s|cluster|clusters|drakelcminterface)(\d+)")

DOT_HEADER = "// Written by `dualarm graph` (dualarm_drake); the next export replaces it.\n"
"""The first line of every ``.dot`` ``write_graph`` writes. It is how ``dualarm graph``
recognises its own files in ``--output``, a folder that is not the tool's (the package's
diagrams/ holds the scenario files too) and so cannot carry a folder marker: a file with
this line is replaced, any other file of the same name is refused. A comment, so Graphviz
ignores it; inside the file, so it travels with a copy."""
SVG_HEADER = ("<!-- Written by `dualarm graph` (dualarm_drake); the next export replaces "
              "it. -->\n")
"""The same for the ``.svg``: an XML comment right after the XML declaration."""


def graphviz_string(diagram: Diagram) -> str:
    """The diagram's Graphviz text (Drake's GetGraphvizString, two levels deep).

    Drake names nodes by system id, which depends on how many systems the process built
    before (and an LCM publisher's bus by its address), and lists edges in hash order; ids
    are renumbered in order of appearance and edges sorted, so the text depends on the
    diagram only.
    """
    text = diagram.GetGraphvizString(max_depth=2)
    ids: dict[str, str] = {}

    def renumber(match: re.Match) -> str:
        new = ids.setdefault(match.group(2), str(len(ids)))
        return match.group(1) + new

    lines = _ID.sub(renumber, text).splitlines()
    # Edges come out in hash-map order: sort each run of edge lines.
    out: list[str] = []
    run: list[str] = []
    for line in lines + [""]:
        if " -> " in line:
            run.append(line)
            continue
        out.extend(sorted(run))
        run = []
        out.append(line)
    return "\n".join(out[:-1]) + "\n"


def dot_text(diagram: Diagram) -> str:
    """The ``.dot`` file ``write_graph`` writes: ``DOT_HEADER`` and ``graphviz_string``."""
    return DOT_HEADER + graphviz_string(diagram)


def is_graph_output(head: bytes) -> bool:
    """Whether a file starting with ``head`` is a ``.dot`` or ``.svg`` ``write_graph`` wrote."""
    return head.startswith(DOT_HEADER.encode()) or SVG_HEADER.encode() in head[:1024]


def _with_svg_header(svg: str) -> str:
    first, nl, rest = svg.partition("\n")
    if first.startswith("<?xml"):  # nothing may come before the XML declaration
        return first + nl + SVG_HEADER + rest
    return SVG_HEADER + svg


def check_graph_targets(stem: Path) -> None:
    """Refuse (``OutputExistsError``) if ``stem.dot`` or ``stem.svg`` exists and is not a
    graph this tool wrote (``is_graph_output``): before anything is built or written."""
    for suffix in (".dot", ".svg"):
        results.check_own_file(Path(stem).with_suffix(suffix), is_graph_output)


def write_graph(diagram: Diagram, stem: Path) -> list[Path]:
    """Write ``stem.dot``, and ``stem.svg`` when Graphviz's ``dot`` program is installed;
    an existing file of either name is replaced only if this tool wrote it
    (``check_graph_targets``)."""
    stem = Path(stem)
    check_graph_targets(stem)
    results.make_folders(stem.parent)
    dot_path = stem.with_suffix(".dot")
    text = dot_text(diagram)
    results.replace_own_file(dot_path, text, is_graph_output)
    written = [dot_path]
    dot = shutil.which("dot")
    if dot is None:
        print(f"note: Graphviz 'dot' not found; wrote {dot_path} only (apt-get install graphviz)")
        return written
    svg_path = stem.with_suffix(".svg")
    svg = subprocess.run([dot, "-Tsvg"], input=text, capture_output=True, text=True, check=True)
    results.replace_own_file(svg_path, _with_svg_header(svg.stdout), is_graph_output)
    written.append(svg_path)
    return written
