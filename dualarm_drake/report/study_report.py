"""The studies' figures and Markdown, from the plain data their ``analyze`` returns
(``app.studies``): one drawing function per figure, each ``(data, path)``, and the summary
tables of ``summary.md`` and of RESULTS.md's "Beyond the paper"."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np

from dualarm_drake.analysis.study_stats import short
from dualarm_drake.report import plotting

# --------------------------------------------------------------------------- figures


def pareto_figure(data: dict, path: Path) -> None:
    """Per law its runs, its Pareto front, its stopped runs and (MSMIC) the runs predicted
    to switch like sgn: tracking error against each of the two chattering metrics."""
    fig, axs = plotting.subplots(1, 2, figsize=(11, 4.2))
    for law in data["laws"]:
        err, ok, sgn_like = law["tracking"], law["complete"], law["predicted_sgn_like"]
        for ax, label, chatter in zip(axs, data["chatter_labels"], law["chatter"], strict=True):
            y, front = chatter["values"], chatter["front"]
            line = ax.plot(err[ok], y[ok], "o", alpha=0.45, label=f"{law['label']} runs")[0]
            ax.plot(err[front], y[front], "-", color=line.get_color(), lw=2,
                    label=f"{law['label']} Pareto front")
            if sgn_like is not None and np.any(sgn_like & ok):
                ax.plot(err[sgn_like & ok], y[sgn_like & ok], "s", mfc="none", ms=9,
                        color="k", label="MSMIC predicted sgn-like")
            if np.any(~ok):
                ax.plot(err[~ok], y[~ok], "x", color=line.get_color(),
                        label=f"{law['label']} stopped early")
            ax.set_xlabel(data["tracking_label"])
            ax.set_ylabel(label)
            ax.set_xscale("log")
            ax.set_yscale("log")
            ax.xaxis.set_minor_formatter(plotting.matplotlib.ticker.NullFormatter())
            ax.grid(alpha=0.3, which="both")
    axs[0].legend(fontsize=7)
    fig.suptitle(f"Chattering vs tracking at matched switching amplitude "
                 f"({short(data['duration_s'])} s runs)")
    fig.tight_layout()
    plotting.save(fig, path)


def comparison_figure(data: dict, path: Path) -> None:
    """Every law's tuning runs and Pareto front (object path RMS against the largest torque
    step), its operating point starred, the rule's step limit dashed; and each law's torque
    spectrum at its operating point (joint A2, after the start transient)."""
    fig, (ax, bx) = plotting.subplots(1, 2, figsize=(12, 4.6))
    # One colour per law, the same in both panels (more laws than the default cycle has).
    palette = plotting.matplotlib.colormaps["tab20"]
    color = {law["label"]: palette(k % 20) for k, law in enumerate(data["fronts"])}
    for law in data["fronts"]:
        pts = np.array(law["points"], float).reshape(-1, 2)
        pts = pts[np.all(np.isfinite(pts) & (pts > 0), axis=1)]
        if not len(pts):
            continue
        order = np.argsort(pts[:, 0])
        front, best = [], np.inf
        for k in order:  # non-dominated: each point with a smaller error than any left of it
            if pts[k, 1] < best:
                front.append(k)
                best = pts[k, 1]
        line = ax.plot(pts[:, 0], pts[:, 1], "o", alpha=0.35, ms=4, color=color[law["label"]])[0]
        ax.plot(pts[front, 0], pts[front, 1], "-", color=line.get_color(), lw=1.8,
                label=law["label"])
        if law.get("chosen") and all(x > 0 for x in law["chosen"]):
            ax.plot(*law["chosen"], "*", color=line.get_color(), ms=14, mec="k")
    ax.axvline(data["step_limit"], color="k", ls="--", lw=1, label="the rule's step limit")
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set_xlabel("largest torque step after 0.2 s [N m]")
    ax.set_ylabel("object path error RMS [mm]")
    ax.grid(alpha=0.3, which="both")
    ax.legend(fontsize=7)
    ax.set_title("Each law's gains swept on the circle (* its operating point)")
    for law in data["spectra"]:
        f, power = np.asarray(law["f"]), np.asarray(law["power"])
        keep = power > 0
        bx.loglog(f[keep], power[keep], lw=1, label=law["label"], color=color.get(law["label"]))
    bx.axvline(10.0, color="k", ls=":", lw=1)
    bx.set_xlabel("frequency [Hz]")
    bx.set_ylabel("joint A2 torque power [N² m² / Hz]")
    bx.grid(alpha=0.3, which="both")
    bx.legend(fontsize=7)
    bx.set_title("Chatter: the torque spectrum at each operating point")
    fig.tight_layout()
    plotting.save(fig, path)


def robustness_figure(data: dict, path: Path) -> None:
    """The empirical CDF of each metric, one step curve per controller (runs where the
    metric is none or never, stopped runs, counted in the legend), with its success
    criterion's line where it has one."""
    fig, axs = plotting.subplots(2, 2, figsize=(11, 7))
    for law in data["laws"]:
        for ax, metric, x in zip(axs.ravel(), data["metrics"], law["sorted"], strict=True):
            n = len(x)
            y = np.arange(1, n + 1) / n
            finite = np.isfinite(x)
            ax.step(x[finite], y[finite], where="post",
                    label=f"{law['label']} ({np.count_nonzero(~finite)} never/none)")
            ax.set_xlabel(metric["label"])
            ax.set_ylabel("share of runs ≤ x")
            ax.set_ylim(0, 1.02)
            ax.grid(alpha=0.3)
    for i, (ax, metric) in enumerate(zip(axs.ravel(), data["metrics"], strict=True)):
        values = np.concatenate([law["sorted"][i] for law in data["laws"]])
        if metric["log"] and np.any(np.isfinite(values) & (values > 0)):
            ax.set_xscale("log")  # (not with no positive value: a short run's squeeze)
        ax.legend(fontsize=7)
    for ax, metric in zip(axs.ravel(), data["metrics"], strict=True):
        if metric.get("limit") is not None and np.isfinite(metric["limit"]):
            ax.axvline(metric["limit"], color="k", ls=":", lw=1)  # its success criterion
    fig.suptitle(f"Monte Carlo robustness: {data['draws']} draws "
                 "per controller (empirical CDFs)")
    fig.tight_layout()
    plotting.save(fig, path)


def sensitivity_oat_figure(data: dict, path: Path) -> None:
    """Settling time and path error against each gain varied alone, with the stability
    rule's bound on that gain."""
    curves, (K0, M0, B0) = data["curves"], data["nominal"]
    m, limit = data["mass_kg"], data["limit"]
    fig, axs = plotting.subplots(2, len(curves), figsize=(4.2 * len(curves), 6.4),
                                 squeeze=False)
    for j, c in enumerate(curves):
        g, x, stable = c["group"], c["x"], c["stable"]
        axs[0, j].plot(x[stable], c["settling"][stable], "o-")
        axs[0, j].plot(x[~stable], np.zeros(np.count_nonzero(~stable)), "rx",
                       label="unstable / stopped")
        axs[1, j].plot(x[stable], c["path_mm"][stable], "o-")
        for ax in axs[:, j]:
            ax.set_xlabel(f"{g} (squeeze axis)")
            ax.grid(alpha=0.3)
            if g == "M_m":
                ax.axvline(K0 * m / limit, color="k", ls=":", lw=1, label=data["rule"])
            if g == "K_eId":
                ax.axvline(limit * M0 / m, color="k", ls=":", lw=1,
                           label=f"{limit:.3g} M_m / m")
        axs[0, j].set_ylabel("squeeze settling time [s]")
        axs[1, j].set_ylabel("object path error RMS [mm]")
        axs[0, j].legend(fontsize=7)
    fig.suptitle("Squeeze-axis impedance, one at a time (others at "
                 f"K_eId = {short(K0)}, M_m = {short(M0)}, B_m = {short(B0)})")
    fig.tight_layout()
    plotting.save(fig, path)


def sensitivity_map_figure(data: dict, path: Path) -> None:
    """The K_eId x M_m map of settling times (× unstable) and the predicted boundary."""
    Ks, Ms, Z = data["K_eId"], data["M_m"], data["settling"]
    m, limit = data["mass_kg"], data["limit"]
    fig, ax = plotting.subplots(figsize=(6.5, 5))
    im = ax.pcolormesh(np.arange(len(Ks) + 1), np.arange(len(Ms) + 1),
                       np.ma.masked_invalid(Z), cmap="viridis", shading="flat")
    for a in range(len(Ms)):
        for b in range(len(Ks)):
            if np.isnan(Z[a, b]):
                ax.text(b + 0.5, a + 0.5, "×", ha="center", va="center", color="red")
    fig.colorbar(im, ax=ax, label="squeeze settling time [s] (× unstable)")
    # The predicted boundary M_m = K_eId m / limit, in the grid's index coordinates.
    kk = np.linspace(Ks[0], Ks[-1], 200)
    ax.plot(np.interp(kk, Ks, np.arange(len(Ks)) + 0.5),
            np.interp(kk * m / limit, Ms, np.arange(len(Ms)) + 0.5, left=np.nan,
                      right=np.nan),
            "w--", label=f"M_m = K_eId × {m:.2f} kg / {limit:.3g}")
    ax.set_xticks(np.arange(len(Ks)) + 0.5, [short(k) for k in Ks])
    ax.set_yticks(np.arange(len(Ms)) + 0.5, [short(x) for x in Ms])
    ax.set_xlabel("K_eId (squeeze axis)")
    ax.set_ylabel("M_m (squeeze axis) [kg]")
    ax.legend(fontsize=7, loc="upper left")
    ax.set_title("Stability map of the squeeze loop")
    fig.tight_layout()
    plotting.save(fig, path)


def sensitivity_boundary_figure(data: dict, path: Path) -> None:
    """The bisection brackets of the squeeze loop's boundary against the derived M_m*: in kg
    against K_eId (left) and relative to M_m* (right), one colour per boundary."""
    rows = data["boundaries"]
    labels = list(dict.fromkeys(b["boundary"] for b in rows))
    fig, axs = plotting.subplots(1, 2, figsize=(10, 4.2))
    for i, label in enumerate(labels):
        mine = sorted((b for b in rows if b["boundary"] == label), key=lambda b: b["K_eId"])
        K = np.array([b["K_eId"] for b in mine])
        star = np.array([b["M_m_star_kg"] for b in mine])
        lo = np.array([np.nan if b["largest_unstable_M_m"] is None
                       else b["largest_unstable_M_m"] for b in mine])
        hi = np.array([np.nan if b["smallest_stable_M_m"] is None
                       else b["smallest_stable_M_m"] for b in mine])
        color = f"C{i}"
        axs[0].plot(K, star, "-", color=color, label=f"{label}: derived M_m*")
        axs[0].vlines(K, lo, hi, color=color, lw=4, alpha=0.6)
        axs[0].plot(K, lo, "x", color=color, label=f"{label}: largest unstable run")
        axs[0].plot(K, hi, "o", mfc="none", color=color, label=f"{label}: smallest stable run")
        x = K * (1 + 0.04 * (i - (len(labels) - 1) / 2))
        axs[1].vlines(x, lo / star, hi / star, color=color, lw=4, alpha=0.6, label=label)
        axs[1].plot(x, lo / star, "x", x, hi / star, "o", color=color, mfc="none")
    axs[1].axhline(1.0, color="k", lw=1)
    axs[1].axhspan(0.98, 1.02, color="0.85", zorder=0, label="±2 % of M_m*")
    axs[0].set_ylabel("M_m (squeeze axis) [kg]")
    axs[1].set_ylabel("observed bracket / derived M_m*")
    Ks = sorted({b["K_eId"] for b in rows})
    for ax in axs:
        ax.set_xlabel("K_eId (squeeze axis)")
        ax.set_xscale("log")
        ax.set_xticks(Ks, [short(k) for k in Ks])
        ax.minorticks_off()
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7)
    axs[0].set_yscale("log")
    ticks = sorted({b["M_m_star_kg"] for b in rows})
    axs[0].set_yticks(ticks, [short(t) for t in ticks], fontsize=7)
    axs[0].minorticks_off()
    fig.suptitle("The squeeze loop's stability boundary: bisection brackets against M_m*")
    fig.tight_layout()
    plotting.save(fig, path)


# --------------------------------------------------------------------------- Markdown


def markdown_table(rows: Sequence[dict], columns: Sequence[str]) -> str:
    """A Markdown table of ``rows`` (a missing cell is empty)."""
    out = ["| " + " | ".join(columns) + " |", "|" + "---|" * len(columns)]
    out += ["| " + " | ".join(str(r.get(c, "")) for c in columns) + " |" for r in rows]
    return "\n".join(out)


def _times(summary: dict) -> str:
    """", their simulations took X s (the last pass: Y s wall time)", or the pass alone for
    a summary written before the runs' time was recorded."""
    if "runs_simulation_s" not in summary:
        return f", {summary['wall_time_s']:.0f} s wall time"
    return (f"; their simulations took {summary['runs_simulation_s']:.0f} s in all (the last "
            f"pass, which a resumed study spends on the runs left: {summary['wall_time_s']:.0f} "
            "s wall time)")


BOUNDARY_COLUMNS = ("period", "K_eId", "derived M_m* [kg]", "r_c", "largest unstable M_m",
                    "smallest stable M_m", "bracket +- [%]", "runs", "agrees")
"""The sensitivity study's boundary table (its ``headline``), in docs/studies.md's order."""


def sensitivity_boundary_markdown(summary: dict) -> str:
    """The sensitivity study's bisection brackets against M_m*, as docs/studies.md embeds
    them (a test checks the page against ``docs/study_sensitivity.json``)."""
    return markdown_table(summary["headline"], BOUNDARY_COLUMNS)


LEADING_COLUMNS = ("study", "period", "law", "controller", "laws (A / B)", "term", "varied",
                   "outcome", "test", "operating point", "K_eId", "M_m", "B_m", "runs", "draws")
"""Columns a table leads with, in this order: what a row is about before what it measured.
A table's rows are dicts, and a study's JSON stores them with sorted keys, so the order is
given here for the summary and the docs alike."""
TRAILING_COLUMNS = ("note",)


def table_columns(rows: Sequence[dict]) -> list[str]:
    """The columns of ``rows``: ``LEADING_COLUMNS`` first, ``TRAILING_COLUMNS`` last, the
    others in the order they first appear."""
    seen = list(dict.fromkeys(c for r in rows for c in r))
    if set(seen) == set(BOUNDARY_COLUMNS):
        return list(BOUNDARY_COLUMNS)
    lead = [c for c in LEADING_COLUMNS if c in seen]
    trail = [c for c in TRAILING_COLUMNS if c in seen]
    return lead + [c for c in seen if c not in lead and c not in trail] + trail


def summary_markdown(summary: dict) -> str:
    """A study's ``summary.md`` from its ``study.json`` (also a section of RESULTS.md): the
    headline table, the switching check, the degradation and attribution tables, the
    figures."""
    head = summary["headline"]
    cols = table_columns(head)
    lines = [f"### {summary['study']} ({summary['kind']})", "",
             summary.get("description", "").strip(), "",
             f"{summary['runs']} runs of {summary['duration_s']:g} s (unless the study file "
             "gives a run its own duration), "
             f"{summary['complete']} complete{_times(summary)}.", ""]
    if "task_space_mass_kg" in summary:
        m = summary["task_space_mass_kg"]
        lines += [f"Arm A's task-space mass along the squeeze at q_start: {m['held']:.2f} kg "
                  f"(other directions held; {m['free']:.2f} kg with them free).", ""]
    if cols:
        lines.append(markdown_table(head, cols))
    check = summary.get("switching_check")
    if check:
        lines += ["", f"MSMIC's sgn-like switching predicted by h λmax(A) > {check['limit']:g} "
                  "(eq. 29 linearised, `sliding_mode.tanh_switching_ratio`) against the runs "
                  f"whose largest torque step exceeds {check['step_fraction']:g} max K_i, over "
                  f"{check['points']} MSMIC points: {check['both']} predicted and measured, "
                  f"{check['predicted only']} predicted only, {check['measured only']} "
                  "measured only."]
    for key, title in (("degradation", "Against each controller's own nominal run (the same "
                        "scenario and white sensor noise, without the model error, the "
                        "bias, the delay and the offset)"),
                       ("attribution", "First-order variance-based indices S1 (± 95 % "
                        "bootstrap) of each outcome on the drawn factors; the random column "
                        "no run depends on shows the estimator's floor")):
        rows = summary.get(key)
        if rows:
            lines += ["", f"{title}:", "", markdown_table(rows, table_columns(rows))]
    for title, rows in summary.get("tables", []):
        if rows:
            lines += ["", f"{title}:", "", markdown_table(rows, table_columns(rows))]
    lines += [""] + [f"![{f}]({f})" for f in summary.get("figures", [])]
    return "\n".join(lines) + "\n"


def beyond_the_paper_section(summaries: Sequence[dict]) -> str:
    """The "Beyond the paper" section of RESULTS.md from the studies' summaries (as
    ``make studies`` copies them to docs/); empty without any."""
    if not summaries:
        return ""
    head = ["## Beyond the paper", "",
            "<!-- GENERATED by `make studies` (dualarm study NAME --docs docs); "
            "do not edit. -->", "",
            "Studies the paper does not make (diagrams/studies.yaml, `dualarm study NAME`): a "
            "fair chattering/tracking comparison, Monte Carlo robustness, the squeeze "
            "loop's sensitivity and stability boundary, and every law tuned by one rule and "
            "compared side by side.", ""]
    return "\n".join(head) + "\n" + "\n".join(summary_markdown(s) for s in summaries)
