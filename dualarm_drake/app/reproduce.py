"""``dualarm reproduce``: every experiment of the paper, figures, and RESULTS.md.

Runs the circle transport (IFC, SMIC(sgn), MSMIC(tanh)) and the disturbance test (SMIC(sgn),
MSMIC(tanh)) through the runner (``runner.run_many``: resumable, a rerun skips finished runs),
then writes the paper's figures, one metrics.json per run and ``RESULTS.md`` with a
claim-by-claim table.
"""

from __future__ import annotations

import dataclasses as dc
import json
import platform
import time
from pathlib import Path

import numpy as np

from dualarm_drake.analysis import stability
from dualarm_drake.analysis.metrics import CHATTER_STEP_NM
from dualarm_drake.app.run import write_snapshots
from dualarm_drake.app.runner import Job, run_many
from dualarm_drake.app.studies import beyond_the_paper_section
from dualarm_drake.base import docs_folder, provenance, reading, results
from dualarm_drake.base.resources import diagrams_dir
from dualarm_drake.model.feasibility import load_scenario
from dualarm_drake.report import plotting
from dualarm_drake.report.render import render_run
from dualarm_drake.robot.iiwa import JOINT_NAMES
from dualarm_drake.scenario.loading import dump_scenario
from dualarm_drake.simulation.simulate import IncompleteRunError

DIAGRAMS = diagrams_dir()
RUNS = (
    ("circle_ifc", "circle_transport.yaml", "ifc"),
    ("circle_smic_sgn", "circle_transport.yaml", "smic_sgn"),
    ("circle_msmic_tanh", "circle_transport.yaml", "msmic_tanh"),
    ("circle_msmic_tanh_no_ff", "circle_transport.yaml", "msmic_tanh_no_ff"),
    ("disturbance_smic_sgn", "disturbance.yaml", "smic_sgn"),
    ("disturbance_smic_sgn_k5", "disturbance.yaml", "smic_sgn_k5"),
    ("disturbance_msmic_tanh", "disturbance.yaml", "msmic_tanh"),
    ("disturbance_msmic_tanh_eq36", "disturbance.yaml", "msmic_tanh_eq36"),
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
    ("Beside Figs. 11-12 (MSMIC): the tools' Cartesian error, what the law tracks",
     "circle_msmic_tanh/cartesian_tracking.png", "fig11_12_msmic_cartesian_tracking.png"),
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
    ("Disturbance test, every joint: SMIC(sgn) (reaching-condition K), SMIC(sgn) with k = 5, "
     "MSMIC(tanh)", "disturbance_all_joints.png", "fig17_18_all_joints.png"),
    ("Section 4.3: Lyapunov function, disturbance test (MSMIC)",
     "disturbance_msmic_tanh/lyapunov.png", "lyapunov_disturbance_msmic.png"),
)
SNAPSHOTS = ("Fig. 10 (MSMIC): snapshots, oblique and top views",
             "circle_msmic_tanh/snapshots.png", "fig10_msmic_snapshots.png")
"""Drawn when reproduce renders (the default), listed first among the figures."""
ANIMATION = ("circle_msmic_tanh/animation.gif", "fig10_msmic_animation.gif")
"""With ``--docs``: the MSMIC circle's animation (``report.render``), copied for the README."""
HEADLINE = tuple(docs for _, _, docs in FIGURES)
REPRODUCE_FILES = ("summary.csv", "summary.json", "fig17_19_disturbance.png",
                   "disturbance_all_joints.png", "claims.json", "RESULTS.md")
"""What ``reproduce`` writes at the top of its folder, besides one folder per run."""


VERDICTS = ("agree", "partly", "differs (better)", "differs (worse)", "differs")
"""``differs (better)`` / ``(worse)``: the measured number is far on the good / bad side of
the paper's; plain ``differs``: the paper's qualitative statement does not hold."""
TIME_FACTOR = 3.0
"""A time read off one of the paper's plots agrees within this factor either way (reading
accuracy of a plot, and gains the paper does not print)."""


@dc.dataclass
class Claim:
    """One row of RESULTS.md: the paper's claim, what we measured, the rule that turns the
    numbers into the verdict (measured quantity, threshold, where the threshold comes from),
    and the reason, chosen by the outcome."""

    where: str
    paper: str
    measured: str
    verdict: str
    reason: str
    rule: str = ""


def make_jobs(duration: float | None = None) -> list[Job]:
    """The five runs (with figures); ``duration`` shortens every run (for tests)."""
    jobs = []
    for name, file, scenario_name in RUNS:
        text = "{}" if duration is None else f"{{duration: {duration}}}"
        scenario = load_scenario(DIAGRAMS / file, scenario_name, text)
        jobs.append(Job(name, dump_scenario(scenario),
                        {"scenario_file": file, "scenario_name": scenario_name},
                        figures=True))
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


def two_sided_time(measured: float | None, paper: float,
                   factor: float = TIME_FACTOR) -> str:
    """Verdict on a time the paper reads off a plot: ``agree`` within ``factor`` either way,
    ``differs (better)`` if shorter than paper / factor, ``differs (worse)`` if longer than
    paper * factor or never reached (None)."""
    if measured is None or measured > paper * factor:
        return "differs (worse)"
    return "differs (better)" if measured < paper / factor else "agree"


def _rule(quantity: str, threshold: str, source: str) -> str:
    return f"{quantity}; {threshold} ({source})"


def claim_fig8(settling_s: float | None, peak_N: float, target_N: float = 15.0) -> Claim:
    """Fig. 8: IFC never brings the internal force into the +-5 % band of 15 N."""
    ok = settling_s is None and peak_N < 0.5 * target_N
    return Claim(
        "§5, Fig. 8", "IFC cannot track the 15 N internal force along y",
        f"IFC internal force peaks at {peak_N:.2f} N; inside ±5 % from: {_fmt(settling_s, 's')}",
        "agree" if ok else "differs",
        f"without the impedance model nothing asks for a squeeze: only inertial loads "
        f"({peak_N:.2g} N)" if ok else
        "IFC produced a squeeze of its own: the nominal path loads the cube along y",
        _rule("IFC peak |F_eI,A,y| and its ±5 % settling time",
              "agree if it never settles and peaks below 50 % of 15 N",
              "the paper's Fig. 8 stays far below 15 N; ±5 % is our settling band"))


def claim_fig9(smic_step: float, msmic_step: float, smic_hf: float, msmic_hf: float) -> Claim:
    """Fig. 9: SMIC(sgn) chatters on the circle, MSMIC(tanh) does not."""
    ok = smic_step >= CHATTER_STEP_NM and smic_step > 100 * msmic_step
    return Claim(
        "§5, Fig. 9", "SMIC(sgn) torques chatter, with periodic oscillation",
        f"largest torque step after 0.2 s {smic_step:.3g} N·m (MSMIC {msmic_step:.2g}); "
        f"power above 10 Hz {smic_hf:.2g} (MSMIC {msmic_hf:.2g})",
        "agree" if ok else "differs",
        f"sgn switches the full K M every tick near s = 0 ({smic_step / max(msmic_step, 1e-12):.0f}"
        "x MSMIC's step)" if ok else "SMIC's torque steps are not far above MSMIC's",
        _rule("largest tick-to-tick torque step over joints after 0.2 s",
              f"agree if SMIC's is >= {CHATTER_STEP_NM:g} N·m and > 100x MSMIC's",
              f"chatter = steps two decades above the smooth law's; {CHATTER_STEP_NM:g} N·m "
              "is visible on the paper's Fig. 9 scale"))


def claim_figs11_12(margin_rad: float, tool_err_max_mm: float | None) -> Claim:
    """Figs. 11-12: the joint angles stay inside their limits."""
    ok = margin_rad > 0.05
    extra = "" if tool_err_max_mm is None else \
        f"; tools' Cartesian error max {tool_err_max_mm:.2g} mm (what the law tracks)"
    return Claim(
        "§5, Figs. 11-12", "MSMIC joint angles smooth, within their limits",
        f"smallest joint-limit margin {margin_rad:.3f} rad{extra}",
        "agree" if ok else "differs",
        "the circle stays inside the workspace" if ok else
        "a joint comes within 0.05 rad of its limit",
        _rule("smallest margin limit - |q| over joints and time",
              "agree if > 0.05 rad", "3 degrees: a joint that close is clipped by the limit"))


def claim_figs13_14(settle_s: float | None, step_after: float) -> Claim:
    """Figs. 13-14: MSMIC's torques have a start transient of about 0.15 s, then are steady."""
    verdict = two_sided_time(settle_s, 0.15)
    reason = {
        "agree": "a start transient of the paper's length",
        "differs (better)": "no start transient: the run starts at the model's gravity torque "
                            "and the reference starts at rest",
        "differs (worse)": "the torques keep stepping long after the paper's 0.15 s",
    }[verdict]
    return Claim(
        "§5, Figs. 13-14", "MSMIC torques transient only at the start, steady by about 0.15 s",
        f"no torque step above 0.1 N·m after {_fmt(settle_s, 's')}; largest step after 0.2 s "
        f"{step_after:.2g} N·m", verdict, reason,
        _rule("t_s: last time any joint's tick-to-tick torque step exceeds 0.1 N·m",
              f"agree if 0.15 s / {TIME_FACTOR:g} <= t_s <= 0.15 s x {TIME_FACTOR:g}",
              "0.15 s read off the paper's Figs. 13-14; 0.1 N·m is 3x MSMIC's steady step"))


def claim_fig15(rms_m: float, max_m: float, smic_rms_m: float, radius: float = 0.2) -> Claim:
    """Fig. 15: MSMIC carries the object round the circle with high accuracy."""
    ok = rms_m < 0.01 * radius
    return Claim(
        "§5, Fig. 15", "high-accuracy circle tracking with MSMIC",
        f"object position error RMS {rms_m * 1e3:.2f} mm, max {max_m * 1e3:.2f} mm "
        f"(SMIC {smic_rms_m * 1e3:.2f} mm RMS)",
        "agree" if ok else "differs",
        f"RMS below 1 % of r, {smic_rms_m / max(rms_m, 1e-12):.1f}x better than SMIC" if ok
        else "RMS error above 1 % of the radius",
        _rule("RMS of |p_obj_d - p_obj| over the run", "agree if < 1 % of r = 2 mm",
              "the paper prints no number; 1 % of the radius is our reading of "
              "'high accuracy'"))


def claim_fig16(settle_s: float | None, err_after: float | None,
                settle_no_ff_s: float | None) -> Claim:
    """Fig. 16: the internal force reaches 15 N at about 1.74 s and stays."""
    verdict = two_sided_time(settle_s, 1.74)
    reason = {
        "agree": "the impedance loop settles in about the paper's time",
        "differs (better)": "the J^T F_eId feed-forward (eq. 19's F_eI in the unified model) "
                            "applies the squeeze from the first tick; without it "
                            f"(msmic_tanh_no_ff) the force settles at {_fmt(settle_no_ff_s, 's')}",
        "differs (worse)": "the force settles later than 3x the paper's 1.74 s, or never",
    }[verdict]
    return Claim(
        "§5, Fig. 16", "internal force tracks 15 N from about t = 1.74 s, then stays",
        f"inside ±5 % of 15 N from {_fmt(settle_s, 's')} (without feed-forward "
        f"{_fmt(settle_no_ff_s, 's')}); RMS error after {_fmt(err_after, 'N')}",
        verdict, reason,
        _rule("t_s: first time after which F_eI,A,y stays within ±5 % of 15 N",
              f"agree if 1.74 s / {TIME_FACTOR:g} <= t_s <= 1.74 s x {TIME_FACTOR:g}",
              "1.74 s printed in the paper's §5"))


def _fig17a_verdict(ratio: float) -> tuple[str, str]:
    """Fig. 17a's rule on the ratio of SMIC's to MSMIC's joint-2 RMS error: one-sided on
    each side of [1/5, 5] (a ratio inside is "no clear gap")."""
    if ratio > 5:
        return "agree", f"SMIC's error is {ratio:.0f}x MSMIC's"
    if ratio < 1 / 5:
        return "differs", f"SMIC tracks {1 / ratio:.0f}x better than MSMIC"
    return "partly", f"SMIC's error is {ratio:.2g}x MSMIC's: no clear gap"


_FIG17A_RULE = _rule("ratio of SMIC's to MSMIC's joint-2 RMS error after 2.5 s",
                     "agree if > 5, differs if < 1/5, partly between",
                     "'poorly' read as visibly worse than MSMIC on the paper's Fig. 17; 5x is "
                     "visible")


def claim_fig17a_same_k(smic_rms: float, msmic_rms: float, k: float) -> Claim:
    """Fig. 17a as the paper compares: SMIC(sgn) and MSMIC(tanh) with the same switching
    gain. Eq. 26 and eq. 29 differ in eta s and in where the switching sits as well as in sgn
    against tanh; the comparison study's ablations separate the terms."""
    verdict, reason = _fig17a_verdict(smic_rms / max(msmic_rms, 1e-12))
    return Claim(
        "§5, Fig. 17a (same k)", "SMIC(sgn) tracks joint 2 poorly under f_d",
        f"the same k = {k:g} rad/s² on every joint (the laws differ in eta s and in where "
        f"the switching sits, not only in sgn/tanh: docs/studies.md, comparison); joint-2 "
        f"RMS error after 2.5 s: SMIC {smic_rms:.3g} rad, MSMIC {msmic_rms:.3g} rad", verdict,
        reason, _FIG17A_RULE)


def claim_fig17a_own_tuning(smic_rms: float, msmic_rms: float, smic_step: float,
                            msmic_step: float) -> Claim:
    """Fig. 17a, each law tuned by its own condition: SMIC's k by its reaching condition,
    MSMIC's by the assumption under eq. 36 (diagrams/disturbance.yaml)."""
    verdict, reason = _fig17a_verdict(smic_rms / max(msmic_rms, 1e-12))
    if verdict == "differs":
        reason += f", at the price of {smic_step:.0f} N·m torque steps (Fig. 19)"
    return Claim(
        "§5, Fig. 17a (own tuning)", "SMIC(sgn) tracks joint 2 poorly under f_d",
        f"SMIC's k by its reaching condition, MSMIC's by the eq. 36 assumption; joint-2 RMS "
        f"error after 2.5 s: SMIC {smic_rms:.3g} rad, MSMIC {msmic_rms:.3g} rad (largest "
        f"torque step {smic_step:.3g} vs {msmic_step:.2g} N·m)", verdict, reason, _FIG17A_RULE)


def claim_fig17b(rms: float, max_: float) -> Claim:
    """Fig. 17b: MSMIC(tanh) tracks joint 2 closely after 2.5 s."""
    ok = rms < 0.01
    return Claim(
        "§5, Fig. 17b", "MSMIC(tanh) joint-2 error small after 2.5 s",
        f"MSMIC joint-2 RMS error after 2.5 s {rms:.3g} rad, max {max_:.3g} rad",
        "agree" if ok else "differs",
        "eta s decays the 0.61 rad start error as e^(-2t)" if ok else
        "the joint-2 error stays above 1 % of the 1 rad amplitude",
        _rule("RMS of q_d - q on joint A2 over t >= 2.5 s", "agree if < 0.01 rad",
              "1 % of the reference's 1 rad amplitude"))


def claim_all_joints(msmic: dict, smic: dict) -> Claim:
    """Figs. 17-18 beyond joint 2: every joint of the disturbed arm holds its reference."""
    def worst(m: dict) -> tuple[str, float, float]:
        j = int(m["q_err_worst_index"])
        name = JOINT_NAMES[j]
        return name, m[f"q_err_rms_after_rad_{name}"], m[f"q_err_max_after_rad_{name}"]

    wm, ws = worst(msmic), worst(smic)
    j2 = msmic["q_err_rms_after_rad"]
    if wm[1] < 0.01:
        verdict, reason = "agree", "every joint stays within 0.01 rad RMS"
    elif j2 < 0.01:
        verdict = "partly"
        reason = (f"joint 2 tracks, but MSMIC's {wm[0]} drifts {wm[1]:.2g} rad RMS: f_d's "
                  "torque on the light wrist joints exceeds their K_i = k M_ii")
    else:
        verdict, reason = "differs", f"MSMIC's joints drift (worst {wm[0]}, {wm[1]:.2g} rad RMS)"
    return Claim(
        "§5, Figs. 17-18, all joints", "(implied) the disturbed arm tracks under f_d; the "
        "paper plots joint 2 only",
        f"worst joint after 2.5 s: MSMIC {wm[0]} {wm[1]:.3g} rad RMS ({wm[2]:.3g} max), "
        f"SMIC {ws[0]} {ws[1]:.3g} rad RMS ({ws[2]:.3g} max)",
        verdict, reason,
        _rule("largest per-joint RMS of q_d - q over t >= 2.5 s (MSMIC)",
              "agree if < 0.01 rad; partly if only joint 2 meets it",
              "the joint-2 threshold of Fig. 17b applied to every joint"))


def claim_fig18(smic_v: float, msmic_v: float) -> Claim:
    """Fig. 18: SMIC's velocity error is large, MSMIC's small."""
    ratio = smic_v / max(msmic_v, 1e-12)
    ok = ratio > 2
    return Claim(
        "§5, Fig. 18", "SMIC velocity error big, MSMIC tracks the velocity",
        f"RMS velocity error after 2.5 s: SMIC {smic_v:.3g}, MSMIC {msmic_v:.3g} rad/s",
        "agree" if ok else "differs",
        f"sgn chatter shows in the velocity ({ratio:.1f}x MSMIC's)" if ok else
        f"SMIC's velocity error is only {ratio:.2g}x MSMIC's",
        _rule("ratio of the joint-2 RMS velocity errors after 2.5 s", "agree if > 2",
              "'big' read as at least twice MSMIC's"))


def claim_fig19(smic: dict, msmic: dict) -> Claim:
    """Fig. 19: SMIC's joint-2 torque chatters by more than 40 N·m; MSMIC removes it.

    One stated measure: the peak-to-peak of the torque's part above 10 Hz after 2.5 s
    (``tau_hf_p2p_Nm``); the largest tick-to-tick step and the power share above 10 Hz are
    reported beside it.
    """
    a, b = smic["tau_hf_p2p_Nm"], msmic["tau_hf_p2p_Nm"]
    if a > 40 and b < 0.1 * a:
        verdict, reason = "agree", "sgn switches the full K_2 M_22 on joint 2 near s = 0"
    elif a > 10 * b:
        verdict = "partly"
        reason = f"SMIC chatters {a / max(b, 1e-12):.0f}x more, but below the paper's 40 N·m"
    else:
        verdict, reason = "differs", "MSMIC chatters about as much as SMIC"
    return Claim(
        "§5, Fig. 19", "SMIC torque chatters by more than 40 N·m; MSMIC removes it",
        f"joint-2 torque above 10 Hz, peak-to-peak: SMIC {a:.3g} N·m, MSMIC {b:.2g} N·m "
        f"(largest step {smic['dtau_max_Nm']:.3g} vs {msmic['dtau_max_Nm']:.2g} N·m; power "
        f"above 10 Hz {smic['tau_hf_frac']:.2g} vs {msmic['tau_hf_frac']:.2g})",
        verdict, reason,
        _rule("peak-to-peak of joint A2's torque above 10 Hz (ideal high-pass), t >= 2.5 s",
              "agree if SMIC > 40 N·m and MSMIC < 10 % of it; partly if SMIC > 10x MSMIC",
              "40 N·m printed in the paper's §5; 10 Hz is ten times the reference's band"))


def claim_theorem1(rho: float, u_star: float) -> Claim:
    """Theorem 1: max_x |x| - x tanh(x / eps) = rho eps with rho = 0.2785, reached at
    x = u* eps."""
    ok = round(rho, 4) == 0.2785
    return Claim(
        "§4.3, Theorem 1", "max over x of abs(x) - x tanh(x/ε) = ρ ε with ρ = 0.2785",
        f"ρ = {rho:.6f} (ε = 10; the same for every ε)", "agree" if ok else "differs",
        f"the maximum is at x = {u_star:.4f} ε" if ok else "the computed maximum is not 0.2785",
        _rule("max of (|x| - x tanh(x/ε)) / ε on a refined grid", "agree if it rounds to 0.2785",
              "the paper's 4 printed digits"))


def claim_eq37_bound(m: dict) -> Claim:
    """Eq. 37 as a bound: where the eq. 36 assumption holds, V stays under the bound."""
    frac = m["lyapunov_assumption_holds_fraction"]
    checked = m["lyapunov_bound_checked_fraction"]
    viol = m["lyapunov_bound_violations_where_assumption_holds"]
    worst = m["lyapunov_bound_max_ratio_after_restart"]
    if viol > 0:
        verdict, reason = "differs", f"V exceeds the bound {viol} times where the assumption holds"
    elif checked < 0.1:
        verdict, reason = "differs", ("the assumption holds on too little of the run "
                                      f"({checked:.0%}) for the bound to say anything")
    else:
        verdict = "agree" if frac == 1.0 else "partly"
        reason = ("the assumption holds throughout and V stays under the bound" if frac == 1.0
                  else f"V stays under the bound on the {checked:.0%} of the run where the "
                  "assumption holds; elsewhere the theorem says nothing")
    return Claim(
        "§4.3, eq. 37 (bound)", "V ≤ e^(-2η t) V(0) + ρε/(2η)(1 - e^(-2η t)) under eq. 36",
        f"MSMIC disturbance run: eq. 36 assumption holds {frac:.0%} of the time; on intervals "
        f"≥ 50 ms where it holds ({checked:.0%} of the run) max V/bound after each restart "
        f"{worst:.3g}, {viol} violations",
        verdict, reason,
        _rule("V = ½ sᵀs against eq. 37 restarted on each interval ≥ 50 ms where the eq. 36 "
              "assumption holds (V/bound is 1 at each restart, so only later samples count)",
              "agree if no violation and the assumption always holds; partly if no violation "
              "on intervals covering ≥ 10 % of the run; differs otherwise",
              "Theorem 2 (comparison lemma) needs the inequality on the whole interval"))


def claim_eq37_limit(m: dict) -> Claim:
    """Eq. 37's limit: V tends to (at most) rho eps / (2 eta)."""
    V, lim = m["lyapunov_V_final"], m["lyapunov_V_limit_rho_eps_over_2eta"]
    ok = V <= lim
    return Claim(
        "§4.3, eq. 37 (limit)", "V → ρε/(2η) (at most), so s stays in a ball",
        f"final V {V:.3g} vs ρε/(2η) = {lim:.3g}", "agree" if ok else "differs",
        "V ends inside the limit" if ok else
        f"V ends {V / lim:.0f}x above the limit: the eq. 36 assumption fails (f_d's torque "
        "exceeds the light joints' K), so eq. 37 does not apply",
        _rule("V = ½ sᵀs at the end of the 10 s disturbance run", "agree if <= ρε/(2η)",
              "the limit of eq. 37 as t → ∞"))


def _common_gain(*names: str) -> float:
    """The one switching gain k that the disturbance scenarios ``names`` all use on every
    joint (read from diagrams/disturbance.yaml, where it is set)."""
    gains = {float(k) for n in names
             for k in load_scenario(DIAGRAMS / "disturbance.yaml", n).controller.switching_gain}
    if len(gains) != 1:
        raise ValueError(f"disturbance.yaml: {', '.join(names)} do not share one switching "
                         f"gain (found {sorted(gains)}); Fig. 17a's same-k row compares them")
    return gains.pop()


def claims(m: dict[str, dict], logs: dict[str, dict]) -> list[Claim]:
    """Each of the paper's claims against the measured numbers (rules in each Claim)."""
    ifc, smic, msmic = m["circle_ifc"], m["circle_smic_sgn"], m["circle_msmic_tanh"]
    no_ff = m.get("circle_msmic_tanh_no_ff", {})
    dsm, dms = m["disturbance_smic_sgn"], m["disturbance_msmic_tanh"]
    dk5, d36 = m["disturbance_smic_sgn_k5"], m["disturbance_msmic_tanh_eq36"]
    lg = logs["circle_msmic_tanh"]
    tool_err = msmic.get("tool_pos_err_max_mm")
    return [
        claim_fig8(ifc.get("fI_settling_time_s"),
                   float(np.abs(logs["circle_ifc"]["F_eI"][:, 1]).max())),
        claim_fig9(smic["dtau_max_Nm_max"], msmic["dtau_max_Nm_max"], smic["tau_hf_frac_max"],
                   msmic["tau_hf_frac_max"]),
        claim_figs11_12(msmic["q_limit_margin_min_rad"], tool_err),
        claim_figs13_14(torque_settling_time(lg["t"], lg["tau"]), msmic["dtau_max_Nm_max"]),
        claim_fig15(msmic["pos_err_rms_m"], msmic["pos_err_max_m"], smic["pos_err_rms_m"]),
        claim_fig16(msmic.get("fI_settling_time_s"), msmic.get("fI_err_rms_after_settling_N"),
                    no_ff.get("fI_settling_time_s")),
        claim_fig17a_same_k(dk5["q_err_rms_after_rad"], dms["q_err_rms_after_rad"],
                            _common_gain("smic_sgn_k5", "msmic_tanh")),
        claim_fig17a_own_tuning(dsm["q_err_rms_after_rad"], d36["q_err_rms_after_rad"],
                                dsm["dtau_max_Nm"], d36["dtau_max_Nm"]),
        claim_fig17b(dms["q_err_rms_after_rad"], dms["q_err_max_after_rad"]),
        claim_all_joints(dms, dsm),
        claim_fig18(dsm["v_err_rms_after_rad_s"], dms["v_err_rms_after_rad_s"]),
        claim_fig19(dsm, dms),
        claim_theorem1(stability.theorem1_constant(10.0), stability.theorem1_maximiser(10.0)),
        claim_eq37_bound(dms),
        claim_eq37_limit(dms),
    ]


def disturbance_figure(logs: dict[str, dict], path: Path) -> None:
    """Figs. 17-19: SMIC(sgn) beside MSMIC(tanh)."""
    fig = plotting.disturbance_tracking(
        {"SMIC(sgn)": logs["disturbance_smic_sgn"], "MSMIC(tanh)": logs["disturbance_msmic_tanh"]},
        joint=1, title="Figs. 17-19: joint 2 of arm A under f_d = 10 sin(t) N")
    plotting.save(fig, path)


def beyond_the_paper(docs: bool) -> str:
    """The studies' section (``app.studies``), from what `make studies` left under docs/."""

    text = beyond_the_paper_section(DIAGRAMS.parent / "docs")
    if not docs:  # RESULTS.md in the output folder: point at the docs/ copies
        text = text.replace("](study_", "](../../docs/study_")
    return text


def all_joints_figure(logs: dict[str, dict], path: Path, after: float) -> None:
    """Every joint's error in the disturbance test, the three controllers side by side."""
    runs = {"SMIC(sgn)": "disturbance_smic_sgn", "SMIC(sgn), k = 5": "disturbance_smic_sgn_k5",
            "MSMIC(tanh)": "disturbance_msmic_tanh"}
    fig = plotting.joint_errors_all({label: logs[name] for label, name in runs.items()
                                     if name in logs}, after=after,
                                    title="Disturbance test: every joint's error q_d - q")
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
        "Each verdict follows from its rule (measured quantity; threshold (where the threshold",
        "comes from)); `differs (better)` / `differs (worse)` mark a number far on the good /",
        f"bad side of the paper's (times agree within a factor {TIME_FACTOR:g} either way).", "",
        "| where | the paper | measured | rule | verdict | why |",
        "|---|---|---|---|---|---|",
    ]
    for c in claim_rows:
        cells = (c.where, c.paper, c.measured, c.rule, c.verdict, c.reason)
        lines.append("| " + " | ".join(x.replace("|", "\\|") for x in cells) + " |")
    lines += ["", "## Figures", ""]
    for caption, rel, copy in figures:
        lines += [f"**{caption}**", "", f"![{caption}]({copy if docs else rel})", ""]
    lines += [beyond_the_paper(docs)]
    lines += ["## Scenarios", ""]
    for job in jobs:
        lines += [f"### {job.name}", "", "```yaml", job.scenario_text.rstrip(), "```",
                  ""]
    lines += ["## Versions", "", "```json", json.dumps(provenance.package_versions(), indent=2),
              "```", "", f"Machine: {platform.machine()}, {platform.system()}.", ""]
    return "\n".join(lines)


def _render_circles(output: Path, jobs: list[Job], animation: bool) -> None:
    """Fig. 10 strips of the circle runs (``report.render``); the MSMIC animation if asked."""

    for job in jobs:
        if job.name.startswith("circle_"):
            write_snapshots(output / job.name)
    if animation:
        render_run(output / "circle_msmic_tanh", strip=False, gif=True)


def reproduce(output: Path, force: bool = False, workers: int | None = None,
              duration: float | None = None, docs: Path | None = None,
              scheduler: str | None = None, progress: bool = True,
              render: bool = True) -> Path:
    """Run everything into ``output``; copy the headline figures to ``docs`` if given.

    The runs go through ``runner.run_many`` (``workers`` local processes, or the cluster at
    ``scheduler``); finished runs already in ``output`` are reused unless ``force``.
    ``render``: each circle run's Fig. 10 snapshots (and, with ``docs``, the MSMIC circle's
    animation for the README).
    """
    output = Path(output)
    command = "make figures" if docs is not None else "dualarm reproduce --output " + str(output)
    start = time.perf_counter()
    jobs = make_jobs(duration)
    figures = ((SNAPSHOTS,) if render else ()) + FIGURES
    copies = [(rel, copy) for _, rel, copy in figures] + ([ANIMATION] if render else [])
    if docs is not None:  # before any run: a refusal there is exit 2 with nothing written
        docs_folder.check_copies(docs, [c for _, c in copies] + ["RESULTS.md", "claims.json"])
    # The folder is claimed before any run (results.claim_folder): created with the marker,
    # or resumed (--force: rerun) only if dualarm made it, holds nothing else and no
    # RESULTS.md, claims.json or figure of the user's; locked for the whole command.
    with results.claim_folder(output, "reproduce", names=REPRODUCE_FILES):
        rows = run_many(jobs, output, scheduler=scheduler, workers=workers, force=force,
                        progress=progress)
        bad = [r for r in rows if r["status"] != "complete"]
        if bad:  # the claims need whole runs; each run's folder says what happened
            raise IncompleteRunError(f"{len(bad)} runs did not complete: " + "; ".join(
                f"{r['name']}: {r['status']}: {r['message']}" for r in bad))
        if render:
            _render_circles(output, jobs, animation=docs is not None)
        # Reused runs' files are read bounded and checked: a damaged one is one line naming it.
        m = {j.name: reading.read_json_limited(output / j.name / "metrics.json",
                                               reading.MAX_TEXT_BYTES, "metrics file")
             for j in jobs}
        logs = {j.name: reading.read_logs(output / j.name / "log.npz") for j in jobs}
        disturbance_figure(logs, output / "fig17_19_disturbance.png")
        all_joints_figure(logs, output / "disturbance_all_joints.png",
                          m["disturbance_msmic_tanh"]["after_s"])
        rows = claims(m, logs)
        results.save_json(output / "claims.json", {"claims": [dc.asdict(c) for c in rows]})
        wall = time.perf_counter() - start
        results.write_text_atomic(output / "RESULTS.md",
                             write_results_md(rows, jobs, wall, command, figures=figures))
        docs_text = write_results_md(rows, jobs, wall, command, docs=True, figures=figures)
        if docs is not None:  # only over copies dualarm wrote there (base.docs_folder)
            contents = {copy: (output / rel).read_bytes() for rel, copy in copies}
            contents["RESULTS.md"] = docs_text.encode("utf-8")
            contents["claims.json"] = results.json_bytes({"claims": [dc.asdict(c) for c in rows]})
            docs_folder.write_copies(docs, contents, command)
    return output
