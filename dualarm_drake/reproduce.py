"""``dualarm reproduce``: every experiment of the paper, figures, and RESULTS.md.

Runs the circle transport (IFC, SMIC(sgn), MSMIC(tanh)) and the disturbance test (SMIC(sgn),
MSMIC(tanh)) in parallel worker processes, then writes the paper's figures, one metrics.json
per run and ``RESULTS.md`` with a claim-by-claim table.
"""

from __future__ import annotations

import dataclasses as dc
import json
import platform
import shutil
import time
from pathlib import Path

import numpy as np

from dualarm_drake import io, plotting, stability
from dualarm_drake.parallel import Job, run_jobs
from dualarm_drake.scenario import dump_scenario, load_scenario
from dualarm_drake.simulate import IncompleteRunError

DIAGRAMS = Path(__file__).resolve().parents[1] / "diagrams"
RUNS = (
    ("circle_ifc", "circle_transport.yaml", "ifc"),
    ("circle_smic_sgn", "circle_transport.yaml", "smic_sgn"),
    ("circle_msmic_tanh", "circle_transport.yaml", "msmic_tanh"),
    ("disturbance_smic_sgn", "disturbance.yaml", "smic_sgn"),
    ("disturbance_msmic_tanh", "disturbance.yaml", "msmic_tanh"),
)
FIGURES = (  # (caption, figure in the output folder, name of its copy under docs/)
    ("Fig. 8 (IFC): internal force", "circle_ifc/internal_force.png",
     "fig08_ifc_internal_force.png"),
    ("Fig. 9 (SMIC): joint torques of arm A", "circle_smic_sgn/torques_A.png",
     "fig09_smic_torques_A.png"),
    ("Fig. 11 (MSMIC): joint positions of arm A", "circle_msmic_tanh/positions_A.png",
     "fig11_msmic_positions_A.png"),
    ("Fig. 12 (MSMIC): joint positions of arm B", "circle_msmic_tanh/positions_B.png",
     "fig12_msmic_positions_B.png"),
    ("Fig. 13 (MSMIC): joint torques of arm A", "circle_msmic_tanh/torques_A.png",
     "fig13_msmic_torques_A.png"),
    ("Fig. 14 (MSMIC): joint torques of arm B", "circle_msmic_tanh/torques_B.png",
     "fig14_msmic_torques_B.png"),
    ("Fig. 15 (MSMIC): object path", "circle_msmic_tanh/object_path.png",
     "fig15_msmic_object_path.png"),
    ("Fig. 16 (MSMIC): internal force", "circle_msmic_tanh/internal_force.png",
     "fig16_msmic_internal_force.png"),
    ("Figs. 17-19: disturbance test, SMIC(sgn) beside MSMIC(tanh)", "fig17_19_disturbance.png",
     "fig17_19_disturbance.png"),
    ("Section 4.3: Lyapunov function, disturbance test (MSMIC)",
     "disturbance_msmic_tanh/lyapunov.png", "lyapunov_disturbance_msmic.png"),
)
SNAPSHOTS = ("Fig. 10 (MSMIC): snapshots, oblique and top views",
             "circle_msmic_tanh/snapshots.png", "fig10_msmic_snapshots.png")
"""Drawn when reproduce renders (the default), listed first among the figures."""
ANIMATION = ("circle_msmic_tanh/animation.gif", "fig10_msmic_animation.gif")
"""With ``--docs``: the MSMIC circle's animation (render.py), copied for the README."""
HEADLINE = tuple(docs for _, _, docs in FIGURES)


@dc.dataclass
class Claim:
    """One row of RESULTS.md."""

    where: str
    paper: str
    measured: str
    verdict: str
    reason: str


def make_jobs(output: Path, duration: float | None = None) -> list[Job]:
    """The five runs; ``duration`` shortens every run (for tests)."""
    jobs = []
    for name, file, scenario_name in RUNS:
        text = "{}" if duration is None else f"{{duration: {duration}}}"
        scenario = load_scenario(DIAGRAMS / file, scenario_name, text)
        jobs.append(Job(name, scenario, output / name))
    return jobs


def _fmt(x, unit: str = "", scale: float = 1.0, digits: int = 3) -> str:
    if x is None:
        return "never"
    return f"{x * scale:.{digits}g}{(' ' + unit) if unit else ''}"


def torque_settling_time(t: np.ndarray, tau: np.ndarray, step: float = 0.1) -> float | None:
    """First time after which no joint's tick-to-tick torque change exceeds ``step`` N m."""
    big = np.flatnonzero(np.any(np.abs(np.diff(tau, axis=0)) > step, axis=1))
    if len(big) == 0:
        return float(t[0])
    k = big[-1] + 1  # the step between samples b and b + 1 is over at t[b + 1]
    return float(t[k]) if k < len(t) else None


def claims(m: dict[str, dict], logs: dict[str, dict]) -> list[Claim]:
    """Each of the paper's claims against the measured numbers."""
    ifc, smic, msmic = m["circle_ifc"], m["circle_smic_sgn"], m["circle_msmic_tanh"]
    dsm, dms = m["disturbance_smic_sgn"], m["disturbance_msmic_tanh"]
    out = []
    f_ifc = float(np.abs(logs["circle_ifc"]["F_eI"][:, 1]).max())
    out.append(Claim(
        "§5, Fig. 8", "IFC cannot track the 15 N internal force along y",
        f"IFC internal force peaks at {f_ifc:.2f} N; settles: "
        f"{_fmt(ifc.get('fI_settling_time_s'), 's')}",
        "agree" if ifc.get("fI_settling_time_s") is None else "differ",
        "without the impedance model nothing asks for a squeeze"))
    out.append(Claim(
        "§5, Fig. 9", "SMIC(sgn) torques chatter, with periodic oscillation",
        f"largest torque step {smic['dtau_max_Nm_max']:.3g} N·m "
        f"(MSMIC {msmic['dtau_max_Nm_max']:.2g}); power above 10 Hz "
        f"{smic['tau_hf_frac_max']:.2g} (MSMIC {msmic['tau_hf_frac_max']:.2g})",
        "agree" if smic["dtau_max_Nm_max"] > 100 * msmic["dtau_max_Nm_max"] else "differ",
        "sgn switches the full K M every tick near s = 0"))
    out.append(Claim(
        "§5, Figs. 11-12", "MSMIC joint angles smooth, within their limits",
        f"smallest joint-limit margin {msmic['q_limit_margin_min_rad']:.3f} rad",
        "agree" if msmic["q_limit_margin_min_rad"] > 0.05 else "differ",
        "the circle stays inside the workspace"))
    lg = logs["circle_msmic_tanh"]
    ts = torque_settling_time(lg["t"], lg["tau"])
    out.append(Claim(
        "§5, Figs. 13-14", "MSMIC torques transient only at the start, steady by about 0.15 s",
        f"no torque step above 0.1 N·m after {_fmt(ts, 's')}; largest step after 0.2 s "
        f"{msmic['dtau_max_Nm_max']:.2g} N·m",
        "agree" if ts is not None and ts <= 0.15 else "differ",
        "the run starts at the model's gravity torque, so there is no start transient"))
    out.append(Claim(
        "§5, Fig. 15", "high-accuracy circle tracking with MSMIC",
        f"object position error RMS {msmic['pos_err_rms_m'] * 1e3:.2f} mm, max "
        f"{msmic['pos_err_max_m'] * 1e3:.2f} mm (SMIC {smic['pos_err_rms_m'] * 1e3:.2f} mm RMS)",
        "agree" if msmic["pos_err_rms_m"] < 2e-3 else "differ",
        "largest error right after each arm passes near a singular pose"))
    out.append(Claim(
        "§5, Fig. 16", "internal force tracks 15 N from about t = 1.74 s, then stays",
        f"inside ±5 % of 15 N from {_fmt(msmic.get('fI_settling_time_s'), 's')}; RMS error "
        f"after {_fmt(msmic.get('fI_err_rms_after_settling_N'), 'N')}",
        "agree" if msmic.get("fI_settling_time_s") is not None
        and msmic["fI_settling_time_s"] <= 1.74 else "differ",
        "faster than the paper: J^T F_eId feed-forward (eq. 19) gives the squeeze at once"))
    out.append(Claim(
        "§5, Fig. 17a", "SMIC(sgn) tracks joint 2 poorly under f_d",
        f"SMIC joint-2 RMS error after 2.5 s {dsm['q_err_rms_after_rad']:.3g} rad",
        "agree" if dsm["q_err_rms_after_rad"] > 5 * dms["q_err_rms_after_rad"] else "differ",
        "K sgn(s) reaches the surface at only k = 5 rad/s² from a 0.61 rad start error"))
    out.append(Claim(
        "§5, Fig. 17b", "MSMIC(tanh) joint-2 error small after 2.5 s",
        f"MSMIC joint-2 RMS error after 2.5 s {dms['q_err_rms_after_rad']:.3g} rad, "
        f"max {dms['q_err_max_after_rad']:.3g} rad",
        "agree" if dms["q_err_rms_after_rad"] < 0.01 else "differ",
        "eta s decays the 0.61 rad start error as e^(-2t)"))
    out.append(Claim(
        "§5, Fig. 18", "SMIC velocity error big, MSMIC tracks the velocity",
        f"RMS velocity error after 2.5 s: SMIC {dsm['v_err_rms_after_rad_s']:.3g}, "
        f"MSMIC {dms['v_err_rms_after_rad_s']:.3g} rad/s",
        "agree" if dsm["v_err_rms_after_rad_s"] > dms["v_err_rms_after_rad_s"] else "differ",
        "sgn chatter shows in the velocity"))
    out.append(Claim(
        "§5, Fig. 19", "SMIC torque chatters by more than 40 N·m; MSMIC removes it",
        f"joint-2 chatter (peak-to-peak above 10 Hz) SMIC {dsm['tau_hf_p2p_Nm']:.3g} N·m, "
        f"MSMIC {dms['tau_hf_p2p_Nm']:.2g} N·m",
        "agree" if dsm["tau_hf_p2p_Nm"] > 40 else
        ("partly" if dsm["tau_hf_p2p_Nm"] > 10 * dms["tau_hf_p2p_Nm"] else "differ"),
        "amplitude is 2 k M_22 = 2 x 5 x M_22: set by our k, not printed in the paper"))
    rho = stability.theorem1_constant(10.0)
    out.append(Claim(
        "§4.3, Theorem 1", "max over x of abs(x) - x tanh(x/ε) = ρ ε with ρ = 0.2785",
        f"ρ = {rho:.6f} (ε = 10; the same for every ε)",
        "agree" if round(rho, 4) == 0.2785 else "differ", "u* = 1.1997 solves the maximum"))
    out.append(Claim(
        "§4.3, eq. 37", "V ≤ e^(-2η t) V(0) + ρε/(2η)(1 - e^(-2η t)), V → ρε/(2η)",
        "disturbance run: assumption of eq. 36 holds "
        f"{dms['lyapunov_assumption_holds_fraction']:.0%} of the time; "
        "where it holds, V against the bound: max ratio "
        f"{dms['lyapunov_bound_max_ratio_where_assumption_holds']:.3f}, "
        f"{dms['lyapunov_bound_violations_where_assumption_holds']} violations; final V "
        f"{dms['lyapunov_V_final']:.3g} vs limit {dms['lyapunov_V_limit_rho_eps_over_2eta']:.3g}",
        _bound_verdict(dms),
        "the bound needs K_i above the disturbance torque; f_d exceeds the light joints' K"))
    return out


def _bound_verdict(m: dict) -> str:
    """eq. 37: agree if V never exceeds the bound where the assumption holds and the
    assumption holds throughout; partly if it only holds in places; differ otherwise."""
    if m["lyapunov_bound_violations_where_assumption_holds"] > 0:
        return "differ"
    return "agree" if m["lyapunov_assumption_holds_fraction"] == 1.0 else "partly"


def disturbance_figure(logs: dict[str, dict], path: Path) -> None:
    """Figs. 17-19: SMIC(sgn) beside MSMIC(tanh)."""
    fig = plotting.disturbance_tracking(
        {"SMIC(sgn)": logs["disturbance_smic_sgn"], "MSMIC(tanh)": logs["disturbance_msmic_tanh"]},
        joint=1, title="Figs. 17-19: joint 2 of arm A under f_d = 10 sin(t) N")
    plotting.save(fig, path)


def write_results_md(claim_rows: list[Claim], jobs: list[Job], wall: float, command: str,
                     docs: bool = False, figures=FIGURES) -> str:
    """RESULTS.md text: claims, figures, parameters, command and versions.

    ``docs``: figure links point at the copies ``make figures`` puts under docs/.
    """
    lines = [
        "# Reproduction of Liu et al. 2021 (Sensors 21, 4653)", "",
        "<!-- GENERATED by `make figures` (dualarm reproduce); do not edit. -->", "",
        f"Produced by `{command}` in {wall:.0f} s wall time on a 2-core machine.", "",
        "## Claims", "",
        "| where | the paper | measured | verdict | why |",
        "|---|---|---|---|---|",
    ]
    for c in claim_rows:
        lines.append(f"| {c.where} | {c.paper} | {c.measured} | {c.verdict} | {c.reason} |")
    lines += ["", "## Figures", ""]
    for caption, rel, copy in figures:
        lines += [f"**{caption}**", "", f"![{caption}]({copy if docs else rel})", ""]
    lines += ["## Scenarios", ""]
    for job in jobs:
        lines += [f"### {job.name}", "", "```yaml", dump_scenario(job.scenario).rstrip(), "```",
                  ""]
    lines += ["## Versions", "", "```json", json.dumps(io.package_versions(), indent=2),
              "```", "", f"Machine: {platform.machine()}, {platform.system()}.", ""]
    return "\n".join(lines)


def _render_circles(results, animation: bool) -> None:
    """Fig. 10 strips of the circle runs (render.py); the MSMIC animation if asked."""
    from dualarm_drake.render import render_run
    from dualarm_drake.run import write_snapshots

    for r in results:
        if r.name.startswith("circle_"):
            write_snapshots(r.output)
    if animation:
        msmic = next(r for r in results if r.name == "circle_msmic_tanh")
        render_run(msmic.output, strip=False, gif=True)


def reproduce(output: Path, force: bool = False, workers: int = 2,
              duration: float | None = None, docs: Path | None = None,
              render: bool = True) -> Path:
    """Run everything into ``output``; copy the headline figures to ``docs`` if given.

    ``render``: each circle run's Fig. 10 snapshots (and, with ``docs``, the MSMIC circle's
    animation for the README).
    """
    output = Path(output)
    command = "make figures" if docs is not None else "dualarm reproduce --output " + str(output)
    start = time.perf_counter()
    with io.output_folder(output, force=force) as tmp:
        jobs = make_jobs(tmp, duration)
        results = run_jobs(jobs, workers=workers)
        failed = [r for r in results if r.error]
        if failed:
            raise RuntimeError("runs failed: " + "; ".join(f"{r.name}: {r.error}"
                                                            for r in failed))
        stopped = [r for r in results if not r.metrics.get("complete", True)]
        if stopped:  # the claims need whole runs; the partial folder is kept as .partial
            raise IncompleteRunError("runs stopped early: " + "; ".join(
                f"{r.name}: {r.metrics['stop_reason']}" for r in stopped))
        figures = ((SNAPSHOTS,) if render else ()) + FIGURES
        if render:
            _render_circles(results, animation=docs is not None)
        m = {r.name: r.metrics for r in results}
        logs = {r.name: io.load_logs(r.output / "log.npz") for r in results}
        disturbance_figure(logs, tmp / "fig17_19_disturbance.png")
        rows = claims(m, logs)
        io.save_json(tmp / "claims.json", {"claims": [dc.asdict(c) for c in rows]})
        wall = time.perf_counter() - start
        io.write_text_atomic(tmp / "RESULTS.md",
                             write_results_md(rows, jobs, wall, command, figures=figures))
        docs_text = write_results_md(rows, jobs, wall, command, docs=True, figures=figures)
    if docs is not None:
        docs = Path(docs)
        docs.mkdir(parents=True, exist_ok=True)
        copies = [(rel, copy) for _, rel, copy in figures] + ([ANIMATION] if render else [])
        for rel, copy in copies:
            shutil.copyfile(output / rel, docs / copy)
        io.write_text_atomic(docs / "RESULTS.md", docs_text)
        io.save_json(docs / "claims.json", {"claims": [dc.asdict(c) for c in rows]})
    return output
