"""Graphviz export of a scenario's diagram (``dualarm graph``)."""

from __future__ import annotations

import re
import shutil
import subprocess
from pathlib import Path

from pydrake.systems.framework import Diagram

from dualarm_drake.base.files import write_text_atomic

_ID = re.compile(r"\b(_|s|cluster|clusters)(\d+)")


def graphviz_string(diagram: Diagram) -> str:
    """The diagram's Graphviz text (Drake's GetGraphvizString, two levels deep).

    Drake names nodes by system id, which depends on how many systems the process built
    before, and lists edges in hash order; ids are renumbered in order of appearance and edges
    sorted, so the text depends on the diagram only.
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


def write_graph(diagram: Diagram, stem: Path) -> list[Path]:
    """Write ``stem.dot``, and ``stem.svg`` when Graphviz's ``dot`` program is installed."""
    stem = Path(stem)
    stem.parent.mkdir(parents=True, exist_ok=True)
    dot_path = stem.with_suffix(".dot")
    text = graphviz_string(diagram)
    write_text_atomic(dot_path, text)
    written = [dot_path]
    dot = shutil.which("dot")
    if dot is None:
        print(f"note: Graphviz 'dot' not found; wrote {dot_path} only (apt-get install graphviz)")
        return written
    svg_path = stem.with_suffix(".svg")
    svg = subprocess.run([dot, "-Tsvg"], input=text, capture_output=True, text=True, check=True)
    write_text_atomic(svg_path, svg.stdout)
    written.append(svg_path)
    return written
