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

from dualarm_drake.analysis import metrics, stability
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
from dualarm_drake.robot.layouts import N_ARM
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
    ("Figs. 17-19: disturbance test, SMIC(sgn) beside MSMIC(tanh) with the same k = 5",
     "fig17_19_disturbance.png", "fig17_19_disturbance.png"),
    ("Figs. 17-19: disturbance test, each law at its own tuning (SMIC(sgn) by its reaching "
     "condition, MSMIC(tanh) by the eq. 36 assumption)", "fig17_19_disturbance_own_tuning.png",
     "fig17_19_disturbance_own_tuning.png"),
    ("Disturbance test, every joint: both pairings' runs", "disturbance_all_joints.png",
     "fig17_18_all_joints.png"),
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
                   "fig17_19_disturbance_own_tuning.png", "disturbance_all_joints.png",
                   "claims.json", "RESULTS.md")
"""What ``reproduce`` writes at the top of its folder, besides one folder per run."""


VERDICTS = ("agree", "partly", "differs (better)", "differs (worse)", "differs",
            "not testable here")
"""``differs (better)`` / ``(worse)``: the measured number is far on the good / bad side of
the paper's; plain ``differs``: the paper's qualitative statement does not hold; ``not
testable here``: no run of this reproduction could contradict the claim (the row says why)."""
NOT_TESTABLE = "not testable here"
TIME_FACTOR = 3.0
"""A time read off one of the paper's plots agrees within this factor either way (reading
accuracy of a plot, and gains the paper does not print)."""
SMOOTH_FRACTION = 0.01
"""Figs. 11-12's "smooth": the joint velocity's part above 10 Hz stays below this share of the
largest reference joint speed (a ripple below 1 % of the curve's scale does not show)."""


@dc.dataclass(frozen=True)
class Pairing:
    """One way of setting SMIC(sgn) beside MSMIC(tanh) in the disturbance test (Figs. 17-19):
    the two runs and how their switching gains were chosen."""

    label: str
    smic: str
    msmic: str
    how: str


PAIRINGS = (
    Pairing("same k", "disturbance_smic_sgn_k5", "disturbance_msmic_tanh",
            "both laws with the same switching gain k on every joint, as the paper prints one "
            "gain matrix"),
    Pairing("own tuning", "disturbance_smic_sgn", "disturbance_msmic_tanh_eq36",
            "SMIC's k by its reaching condition, MSMIC's by the assumption under eq. 36"),
)
"""Figs. 17-19 are judged in both pairings, every row by the same rule."""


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
    """The runs of ``RUNS`` (with figures); ``duration`` shortens every run (for tests)."""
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
    """Fig. 8: IFC cannot track the 15 N internal force. IFC has no force target by design
    (laws/ifc.py: xi = 0, no feed-forward), so the claim holds by construction: not testable
    here. What can fail is a squeeze IFC makes of its own (a wrong grasp geometry or a
    squeeze command leaking into IFC): that is ``differs``."""
    ok = settling_s is None and peak_N < 0.5 * target_N
    return Claim(
        "§5, Fig. 8", "IFC cannot track the 15 N internal force along y",
        f"IFC internal force peaks at {peak_N:.2f} N; inside ±5 % from: {_fmt(settling_s, 's')}",
        NOT_TESTABLE if ok else "differs",
        "IFC has no force target by design (no impedance, no squeeze command), so it cannot "
        f"track 15 N in any run of ours; it makes no squeeze of its own ({peak_N:.2g} N of "
        "inertial load)" if ok else
        "IFC produced a squeeze of its own, which nothing in it commands: the reproduction "
        "loads the cube along y",
        _rule("IFC peak |F_eI,A,y| and its ±5 % settling time",
              "not testable here if it never settles and peaks below 50 % of 15 N, differs "
              "otherwise", "IFC commands no squeeze, so only a fault of the reproduction can "
              "make one; ±5 % is our settling band"))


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


def claim_figs11_12(margin_rad: float, tool_err_max_mm: float | None, v_hf_rad_s: float,
                    v_ref_rad_s: float, smic_v_hf_rad_s: float) -> Claim:
    """Figs. 11-12: the joint angles run smoothly, without chattering, inside their limits.

    Smooth: the peak-to-peak of the joint velocity's part above 10 Hz
    (``metrics.high_frequency_peak_to_peak``) below ``SMOOTH_FRACTION`` of the largest
    reference joint speed; SMIC(sgn)'s value is printed beside it (a chattering run fails).
    """
    inside = margin_rad > 0.05
    smooth = v_hf_rad_s < SMOOTH_FRACTION * v_ref_rad_s
    extra = "" if tool_err_max_mm is None else \
        f"; tools' Cartesian error max {tool_err_max_mm:.2g} mm (what the law tracks)"
    if inside and smooth:
        reason = (f"the circle stays inside the workspace and the joints do not chatter "
                  f"(SMIC's velocity ripple {smic_v_hf_rad_s / max(v_hf_rad_s, 1e-12):.0f}x "
                  "MSMIC's)")
    else:
        reason = "; ".join(
            ([] if inside else ["a joint comes within 0.05 rad of its limit"])
            + ([] if smooth else ["the joint velocities chatter: ripple above 10 Hz at "
                                  f"{v_hf_rad_s / v_ref_rad_s:.1%} of the reference speed"]))
    return Claim(
        "§5, Figs. 11-12", "MSMIC joint angles smooth, without chattering, within their limits",
        f"smallest joint-limit margin {margin_rad:.3f} rad; joint velocity above 10 Hz, "
        f"peak-to-peak {v_hf_rad_s:.2g} rad/s against a largest reference speed of "
        f"{v_ref_rad_s:.3g} rad/s (SMIC(sgn) at the same k {smic_v_hf_rad_s:.2g} rad/s){extra}",
        "agree" if inside and smooth else "differs", reason,
        _rule("smallest margin limit - |q| over joints and time; largest peak-to-peak over "
              "joints of v above 10 Hz after 0.2 s",
              f"agree if the margin > 0.05 rad and the ripple < {SMOOTH_FRACTION * 100:g} % of "
              "max |v_d|", "3 degrees: a joint that close is clipped by the limit; a ripple "
              "below 1 % of a curve's scale does not show on the paper's plots"))


def claim_figs13_14_start(first_step_Nm: float, ifc_first_step_Nm: float) -> Claim:
    """Figs. 13-14's start transient: not testable here. The law block starts at the model's
    gravity torque at q_start (laws/base.py) and the reference starts at rest, so no run of
    ours has the paper's start transient to compare; the first ticks' steps are printed."""
    return Claim(
        "§5, Figs. 13-14 (start)", "MSMIC torques transient only in the initial moment",
        f"largest torque step over the first two ticks {first_step_Nm:.2g} N·m (IFC, which "
        f"commands no squeeze, {ifc_first_step_Nm:.2g} N·m)", NOT_TESTABLE,
        "the run starts at the model's gravity torque and the reference at rest: the only "
        "start event is the squeeze switching on in the first ticks, nothing that could last "
        "the paper's 0.15 s, so there is no start transient to compare with the paper's",
        _rule("the start itself", "not testable here",
              "the paper's transient comes from a start our runs do not have"))


def claim_figs13_14_steady(settle_s: float | None, step_after: float) -> Claim:
    """Figs. 13-14: MSMIC's torques are steady (no chatter) from about 0.15 s on."""
    ok = settle_s is not None and settle_s <= 0.15 * TIME_FACTOR
    return Claim(
        "§5, Figs. 13-14 (steady)", "MSMIC torques steady from about t = 0.15 s, no periodic "
        "chattering thereafter",
        f"no torque step above {CHATTER_STEP_NM:g} N·m after {_fmt(settle_s, 's')}; largest "
        f"step after {0.15 * TIME_FACTOR:g} s {step_after:.2g} N·m",
        "agree" if ok else "differs (worse)",
        "the torques hold steady from the start on" if ok else
        f"the torques keep stepping by more than {CHATTER_STEP_NM:g} N·m after the paper's "
        "0.15 s",
        _rule(f"t_s: last time any joint's tick-to-tick torque step exceeds {CHATTER_STEP_NM:g}"
              " N·m", f"agree if t_s <= 0.15 s x {TIME_FACTOR:g}, differs (worse) otherwise",
              "0.15 s read off the paper's Figs. 13-14; the chatter line of Fig. 9"))


def claim_fig15(rms_m: float, max_m: float, smic_rms_m: float, k: float,
                smic_best: tuple[float, float] | None = None,
                msmic_best: tuple[float, float] | None = None, radius: float = 0.2) -> Claim:
    """Fig. 15: MSMIC carries the object round the circle with high accuracy. Beside it SMIC
    at the same k and, if the pareto study has run, each law's best point over its gains
    ((k, path RMS [m]))."""
    ok = rms_m < 0.01 * radius
    ratio = smic_rms_m / max(rms_m, 1e-12)
    versus = f"{ratio:.1f}x better than SMIC at the same k = {k:g}"
    if smic_best is not None and smic_best[1] < smic_rms_m:
        versus += (f", not at every k: at its best point of the pareto study (k = "
                   f"{smic_best[0]:.3g}) SMIC reaches {smic_best[1] * 1e3:.2g} mm")
        if msmic_best is not None:
            versus += (f", MSMIC at its best (k = {msmic_best[0]:.3g}) "
                       f"{msmic_best[1] * 1e3:.2g} mm")
    return Claim(
        "§5, Fig. 15", "high-accuracy circle tracking with MSMIC",
        f"object position error RMS {rms_m * 1e3:.2f} mm, max {max_m * 1e3:.2f} mm "
        f"(SMIC at the same k = {k:g}: {smic_rms_m * 1e3:.2f} mm RMS)",
        "agree" if ok else "differs",
        f"RMS below 1 % of r; {versus}" if ok else "RMS error above 1 % of the radius",
        _rule("RMS of |p_obj_d - p_obj| over the run", "agree if < 1 % of r = 2 mm",
              "the paper prints no number; 1 % of the radius is our reading of "
              "'high accuracy'"))


def claim_fig16(settle_no_ff_s: float | None, err_after_no_ff: float | None,
                settle_ff_s: float | None) -> Claim:
    """Fig. 16: the internal force reaches 15 N at about 1.74 s and stays. Judged on eq. 29 as
    printed (``msmic_tanh_no_ff``): the circle's J^T F_eId feed-forward is an addition of
    ours (docs/DESIGN.md §10) that applies the squeeze from the first tick."""
    verdict = two_sided_time(settle_no_ff_s, 1.74)
    reason = {
        "agree": "the impedance loop settles in about the paper's time",
        "differs (better)": "eq. 29's impedance loop alone settles "
                            f"{1.74 / max(settle_no_ff_s or 1.74, 1e-12):.0f}x sooner than the "
                            "paper's 1.74 s",
        "differs (worse)": "the force settles later than 3x the paper's 1.74 s, or never",
    }[verdict]
    return Claim(
        "§5, Fig. 16", "internal force tracks 15 N from about t = 1.74 s, then stays",
        f"eq. 29 as printed (no feed-forward): inside ±5 % of 15 N from "
        f"{_fmt(settle_no_ff_s, 's')}, RMS error after {_fmt(err_after_no_ff, 'N')}; with the "
        f"added J^T F_eId feed-forward, which eq. 29 does not have (the figure's run): from "
        f"{_fmt(settle_ff_s, 's')}",
        verdict, reason,
        _rule("t_s: first time after which F_eI,A,y stays within ±5 % of 15 N, eq. 29 "
              "without the feed-forward", f"agree if 1.74 s / {TIME_FACTOR:g} <= t_s <= 1.74 s"
              f" x {TIME_FACTOR:g}", "1.74 s printed in the paper's §5"))


def _fig17a_verdict(ratio: float) -> tuple[str, str]:
    """Fig. 17a's rule on the ratio of SMIC's to MSMIC's joint-2 RMS error: one-sided on
    each side of [1/5, 5] (a ratio inside is "no clear gap")."""
    if ratio > 5:
        return "agree", f"SMIC's error is {ratio:.0f}x MSMIC's"
    if ratio < 1 / 5:
        return "differs", f"SMIC tracks {1 / ratio:.0f}x better than MSMIC"
    return "partly", f"SMIC's error is {ratio:.2g}x MSMIC's: no clear gap"


def _where(fig: str, pairing: Pairing) -> str:
    return f"§5, {fig} ({pairing.label})"


def claim_fig17a(p: Pairing, gains: str, smic: dict, msmic: dict) -> Claim:
    """Fig. 17a: SMIC(sgn) tracks joint 2 poorly under f_d, in pairing ``p`` (``gains`` says
    how its switching gains were set). With the same k the laws still differ in eta s and in
    where the switching sits as well as in sgn against tanh; the comparison study's ablations
    separate the terms."""
    a, b = smic["q_err_rms_after_rad"], msmic["q_err_rms_after_rad"]
    verdict, reason = _fig17a_verdict(a / max(b, 1e-12))
    if verdict == "differs":
        reason += f", at the price of {smic['dtau_max_Nm']:.0f} N·m torque steps (Fig. 19)"
    return Claim(
        _where("Fig. 17a", p), "SMIC(sgn) tracks joint 2 poorly under f_d",
        f"{gains}; joint-2 RMS error after 2.5 s: SMIC {a:.3g} rad, MSMIC {b:.3g} rad",
        verdict, reason,
        _rule("ratio of SMIC's to MSMIC's joint-2 RMS error after 2.5 s",
              "agree if > 5, differs if < 1/5, partly between",
              "'poorly' read as visibly worse than MSMIC on the paper's Fig. 17; 5x is "
              "visible"))


def claim_fig17b(p: Pairing, msmic: dict) -> Claim:
    """Fig. 17b: MSMIC(tanh) tracks joint 2 closely after 2.5 s (pairing ``p``'s MSMIC)."""
    rms, max_ = msmic["q_err_rms_after_rad"], msmic["q_err_max_after_rad"]
    ok = rms < 0.01
    return Claim(
        _where("Fig. 17b", p), "MSMIC(tanh) joint-2 error small after 2.5 s",
        f"MSMIC joint-2 RMS error after 2.5 s {rms:.3g} rad, max {max_:.3g} rad",
        "agree" if ok else "differs",
        "eta s decays the 0.61 rad start error as e^(-2t)" if ok else
        "the joint-2 error stays above 1 % of the 1 rad amplitude",
        _rule("RMS of q_d - q on joint A2 over t >= 2.5 s", "agree if < 0.01 rad",
              "1 % of the reference's 1 rad amplitude"))


def claim_all_joints(p: Pairing, smic: dict, msmic: dict) -> Claim:
    """Figs. 17-18 beyond joint 2: every joint of the disturbed arm holds its reference
    (pairing ``p``; the verdict is MSMIC's, the claim's law, SMIC's printed beside)."""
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
        _where("Figs. 17-18, all joints", p), "(implied) the disturbed arm tracks under f_d; "
        "the paper plots joint 2 only",
        f"worst joint after 2.5 s: MSMIC {wm[0]} {wm[1]:.3g} rad RMS ({wm[2]:.3g} max), "
        f"SMIC {ws[0]} {ws[1]:.3g} rad RMS ({ws[2]:.3g} max)",
        verdict, reason,
        _rule("largest per-joint RMS of q_d - q over t >= 2.5 s (MSMIC)",
              "agree if < 0.01 rad; partly if only joint 2 meets it",
              "the joint-2 threshold of Fig. 17b applied to every joint"))


def claim_fig18(p: Pairing, smic: dict, msmic: dict) -> Claim:
    """Fig. 18: SMIC's velocity error is large, MSMIC's small (pairing ``p``)."""
    smic_v, msmic_v = smic["v_err_rms_after_rad_s"], msmic["v_err_rms_after_rad_s"]
    ratio = smic_v / max(msmic_v, 1e-12)
    ok = ratio > 2
    return Claim(
        _where("Fig. 18", p), "SMIC velocity error big, MSMIC tracks the velocity",
        f"RMS velocity error after 2.5 s: SMIC {smic_v:.3g}, MSMIC {msmic_v:.3g} rad/s",
        "agree" if ok else "differs",
        f"SMIC's velocity error is {ratio:.1f}x MSMIC's" if ok else
        f"SMIC's velocity error is only {ratio:.2g}x MSMIC's",
        _rule("ratio of the joint-2 RMS velocity errors after 2.5 s", "agree if > 2",
              "'big' read as at least twice MSMIC's"))


def claim_fig19(p: Pairing, smic: dict, msmic: dict) -> Claim:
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
        _where("Fig. 19", p), "SMIC torque chatters by more than 40 N·m; MSMIC removes it",
        f"joint-2 torque above 10 Hz, peak-to-peak: SMIC {a:.3g} N·m, MSMIC {b:.2g} N·m "
        f"(largest step {smic['dtau_max_Nm']:.3g} vs {msmic['dtau_max_Nm']:.2g} N·m; power "
        f"above 10 Hz {smic['tau_hf_frac']:.2g} vs {msmic['tau_hf_frac']:.2g})",
        verdict, reason,
        _rule("peak-to-peak of joint A2's torque above 10 Hz (ideal high-pass), t >= 2.5 s",
              "agree if SMIC > 40 N·m and MSMIC < 10 % of it; partly if SMIC > 10x MSMIC",
              "40 N·m printed in the paper's §5; 10 Hz is ten times the reference's band"))


PAIRED_ROWS = ("Fig. 17a", "Fig. 17b", "Figs. 17-18, all joints", "Fig. 18", "Fig. 19")
"""The disturbance rows, each given once per pairing (``PAIRINGS``)."""


def paired_claims(p: Pairing, gains: str, smic: dict, msmic: dict) -> list[Claim]:
    """The rows of ``PAIRED_ROWS`` for one pairing of the disturbance runs."""
    return [claim_fig17a(p, gains, smic, msmic), claim_fig17b(p, msmic),
            claim_all_joints(p, smic, msmic), claim_fig18(p, smic, msmic),
            claim_fig19(p, smic, msmic)]


_SCORE = {"agree": 2, "partly": 1}


def pairing_summary(rows: list[Claim]) -> str:
    """Which pairing the paper's Figs. 17-19 match: each pairing's verdicts on the rows of
    ``PAIRED_ROWS``; the better match has fewer ``differs``, then more ``agree``."""
    by = {p.label: [c for c in rows if c.where.endswith(f"({p.label})")] for p in PAIRINGS}
    key = {lab: (-sum(c.verdict.startswith("differs") for c in cs),
                 sum(_SCORE.get(c.verdict, 0) for c in cs)) for lab, cs in by.items()}
    best = max(by, key=lambda lab: key[lab])
    tie = sum(key[lab] == key[best] for lab in by) > 1

    def row(c: Claim, label: str) -> str:
        return c.where.removeprefix("§5, ").removesuffix(f" ({label})")

    parts = [f"- *{p.label}* ({p.how}): " + "; ".join(f"{row(c, p.label)}: {c.verdict}"
                                                        for c in by[p.label]) for p in PAIRINGS]
    short = [row(c, best) for c in by[best] if c.verdict != "agree"]
    if tie:
        verdict = "Neither pairing matches the paper's figures better than the other."
    elif not short:
        verdict = f"The paper's figures match the *{best}* pairing in full."
    else:
        verdict = (f"The paper's figures match the *{best}* pairing best, not in full "
                   f"(short of agree: {'; '.join(short)}).")
    return "\n".join(["**Figs. 17-19, both pairings.** " + verdict, "", *parts])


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


def claim_eq37_bound(label: str, m: dict) -> Claim:
    """Eq. 37 as the paper states it: V stays under the bound from the run's start
    (``stability.bound_from_start``). The restart on each interval where the eq. 36
    assumption holds, which is 1 at each restart, is printed as the diagnosis, not judged."""
    ratio = m["lyapunov_bound_from_start_max_ratio"]
    first = m["lyapunov_bound_from_start_first_violation_s"]
    over = m["lyapunov_bound_from_start_violation_fraction"]
    frac = m["lyapunov_assumption_holds_fraction"]
    viol = m["lyapunov_bound_violations_where_assumption_holds"]
    checked = m["lyapunov_bound_checked_fraction"]
    last = m["lyapunov_bound_from_start_last_violation_s"]
    fails = m["lyapunov_assumption_first_failure_s"]
    ok = first is None
    if ok:
        reason = "V stays under the bound from the start"
    else:
        reason = (f"V exceeds the bound by up to {ratio:.3g}x between t = {first:.3g} and "
                  f"{last:.3g} s: the eq. 36 assumption, the theorem's premise, fails from "
                  f"t = {_fmt(fails, 's')} and holds {frac:.0%} of the time")
        if viol == 0:
            reason += "; where it holds, V obeys the bound restarted there"
    return Claim(
        f"§4.3, eq. 37 (bound, {label})",
        "V ≤ e^(-2η t) V(0) + ρε/(2η)(1 - e^(-2η t)) under eq. 36",
        f"MSMIC disturbance run: max V/bound from the start {ratio:.3g}, above it on "
        f"{over:.1%} of the run; eq. 36 assumption holds {frac:.0%} of the time; restarted on "
        f"each interval ≥ 50 ms where it holds ({checked:.0%} of the run): {viol} violations",
        "agree" if ok else "differs", reason,
        _rule("V = ½ sᵀs against eq. 37 from the first logged s (V(0) of the run) at every "
              "sample", "agree if V ≤ bound throughout (1e-6 relative for round-off), differs "
              "otherwise", "the paper states the bound from t = 0"))


def claim_eq37_limit(label: str, m: dict) -> Claim:
    """Eq. 37's limit: V tends to (at most) rho eps / (2 eta)."""
    V, lim = m["lyapunov_V_final"], m["lyapunov_V_limit_rho_eps_over_2eta"]
    ok = V <= lim
    return Claim(
        f"§4.3, eq. 37 (limit, {label})", "V → ρε/(2η) (at most), so s stays in a ball",
        f"final V {V:.3g} vs ρε/(2η) = {lim:.3g}", "agree" if ok else "differs",
        "V ends inside the limit" if ok else
        f"V ends {V / lim:.0f}x above the limit: the eq. 36 assumption fails (f_d's torque "
        "exceeds the light joints' K), so eq. 37 does not apply",
        _rule("V = ½ sᵀs at the end of the 10 s disturbance run", "agree if <= ρε/(2η)",
              "the limit of eq. 37 as t → ∞"))


def _gains(run: str) -> list[float]:
    """The switching gains k of disturbance run ``run`` (diagrams/disturbance.yaml)."""
    name = run.removeprefix("disturbance_")
    return [float(k) for k in
            load_scenario(DIAGRAMS / "disturbance.yaml", name).controller.switching_gain]


def _common_gain(*names: str) -> float:
    """The one switching gain k that the disturbance scenarios ``names`` all use on every
    joint (read from diagrams/disturbance.yaml, where it is set)."""
    gains = {float(k) for n in names
             for k in load_scenario(DIAGRAMS / "disturbance.yaml", n).controller.switching_gain}
    if len(gains) != 1:
        raise ValueError(f"disturbance.yaml: {', '.join(names)} do not share one switching "
                         f"gain (found {sorted(gains)}); Fig. 17a's same-k row compares them")
    return gains.pop()


def pairing_gains(p: Pairing) -> str:
    """How pairing ``p``'s gains read in its rows, from the scenario file."""
    if p.label == "same k":
        k = _common_gain(*(r.removeprefix("disturbance_") for r in (p.smic, p.msmic)))
        return (f"the same k = {k:g} rad/s² on every joint (the laws differ in eta s and in "
                "where the switching sits, not only in sgn/tanh: docs/studies.md, comparison)")
    arm_a = [f"{k:g}" for k in _gains(p.smic)[:N_ARM]], [f"{k:g}" for k in _gains(p.msmic)[:N_ARM]]
    return (f"SMIC k = [{', '.join(arm_a[0])}] on arm A by its reaching condition, MSMIC "
            f"k = [{', '.join(arm_a[1])}] by the eq. 36 assumption (rad/s²)")


def best_path_rms(docs: Path) -> dict[str, tuple[float, float]]:
    """Each law's best circle point over the pareto study's grid, ``{label: (k, object path
    RMS error [m])}`` (docs/study_pareto.json, ``make studies``); empty if that file is
    absent."""
    path = docs / "study_pareto.json"
    if not path.is_file():
        return {}
    data = reading.read_json_limited(path, reading.MAX_TEXT_BYTES, "study file")
    best: dict[str, tuple[float, float]] = {}
    for pt in data.get("points", []):
        try:
            if pt["run"] == "complete":
                k, rms = float(pt["k"]), 1e-3 * float(pt["object path error RMS [mm]"])
                if pt["law"] not in best or rms < best[pt["law"]][1]:
                    best[pt["law"]] = (k, rms)
        except (KeyError, TypeError, ValueError) as err:
            raise ValueError(f"{path}: a point without its law, k or path error "
                             f"({err})") from None
    return best


def claims(m: dict[str, dict], logs: dict[str, dict],
           pareto_best: dict[str, tuple[float, float]] | None = None) -> list[Claim]:
    """Each of the paper's claims against the measured numbers (rules in each Claim).

    ``pareto_best``: each law's best circle point over the pareto study's grid
    (``best_path_rms``), printed beside Fig. 15."""
    ifc, smic, msmic = m["circle_ifc"], m["circle_smic_sgn"], m["circle_msmic_tanh"]
    no_ff = m["circle_msmic_tanh_no_ff"]
    lg, ls = logs["circle_msmic_tanh"], logs["circle_smic_sgn"]
    tool_err = msmic.get("tool_pos_err_max_mm")
    transient = msmic["transient_s"]
    v_hf = {n: float(np.max(metrics.high_frequency_peak_to_peak(x["t"], x["v"], transient)))
            for n, x in (("msmic", lg), ("smic", ls))}
    steady_after = 0.15 * TIME_FACTOR
    tail = lg["t"] >= min(steady_after, lg["t"][-2])
    rows = [
        claim_fig8(ifc.get("fI_settling_time_s"),
                   float(np.abs(logs["circle_ifc"]["F_eI"][:, 1]).max())),
        claim_fig9(smic["dtau_max_Nm_max"], msmic["dtau_max_Nm_max"], smic["tau_hf_frac_max"],
                   msmic["tau_hf_frac_max"]),
        claim_figs11_12(msmic["q_limit_margin_min_rad"], tool_err, v_hf["msmic"],
                        float(np.abs(lg["v_d"]).max()), v_hf["smic"]),
        claim_figs13_14_start(*(float(np.abs(np.diff(x["tau"][:3], axis=0)).max())
                                for x in (lg, logs["circle_ifc"]))),
        claim_figs13_14_steady(torque_settling_time(lg["t"], lg["tau"], CHATTER_STEP_NM),
                               float(np.abs(np.diff(lg["tau"][tail], axis=0)).max())),
        claim_fig15(msmic["pos_err_rms_m"], msmic["pos_err_max_m"], smic["pos_err_rms_m"],
                    _circle_gain(), (pareto_best or {}).get("SMIC(sgn)"),
                    (pareto_best or {}).get("MSMIC(tanh)")),
        claim_fig16(no_ff.get("fI_settling_time_s"), no_ff.get("fI_err_rms_after_settling_N"),
                    msmic.get("fI_settling_time_s")),
    ]
    for p in PAIRINGS:
        rows += paired_claims(p, pairing_gains(p), m[p.smic], m[p.msmic])
    rows.append(claim_theorem1(stability.theorem1_constant(10.0),
                               stability.theorem1_maximiser(10.0)))
    for p in PAIRINGS:
        rows.append(claim_eq37_bound(_msmic_label(p), m[p.msmic]))
    for p in PAIRINGS:
        rows.append(claim_eq37_limit(_msmic_label(p), m[p.msmic]))
    return rows


def _msmic_label(p: Pairing) -> str:
    """Pairing ``p``'s MSMIC run, named by its gains, for the eq. 37 rows."""
    return "MSMIC at k = 5" if p.label == "same k" else "MSMIC at its eq. 36 gains"


def _circle_gain() -> float:
    """The switching gain k SMIC and MSMIC share on the circle (circle_transport.yaml)."""
    gains = {float(k) for n in ("smic_sgn", "msmic_tanh")
             for k in load_scenario(DIAGRAMS / "circle_transport.yaml", n)
             .controller.switching_gain}
    if len(gains) != 1:
        raise ValueError("circle_transport.yaml: smic_sgn and msmic_tanh do not share one "
                         f"switching gain (found {sorted(gains)}); Fig. 15 compares them")
    return gains.pop()


RUN_LABELS = {
    "disturbance_smic_sgn_k5": "SMIC(sgn), k = 5",
    "disturbance_msmic_tanh": "MSMIC(tanh), k = 5",
    "disturbance_smic_sgn": "SMIC(sgn), reaching-condition k",
    "disturbance_msmic_tanh_eq36": "MSMIC(tanh), eq. 36 k",
}
PAIRING_FIGURES = {"same k": "fig17_19_disturbance.png",
                   "own tuning": "fig17_19_disturbance_own_tuning.png"}


def disturbance_figure(logs: dict[str, dict], p: Pairing, path: Path) -> None:
    """Figs. 17-19: SMIC(sgn) beside MSMIC(tanh) in pairing ``p``."""
    fig = plotting.disturbance_tracking(
        {RUN_LABELS[p.smic]: logs[p.smic], RUN_LABELS[p.msmic]: logs[p.msmic]}, joint=1,
        title=f"Figs. 17-19 ({p.label}): joint 2 of arm A under f_d = 10 sin(t) N")
    plotting.save(fig, path)


def beyond_the_paper(docs: bool) -> str:
    """The studies' section (``app.studies``), from what `make studies` left under docs/."""

    text = beyond_the_paper_section(DIAGRAMS.parent / "docs")
    if not docs:  # RESULTS.md in the output folder: point at the docs/ copies
        text = text.replace("](study_", "](../../docs/study_")
    return text


def all_joints_figure(logs: dict[str, dict], path: Path, after: float) -> None:
    """Every joint's error in the disturbance test, the three controllers side by side."""
    fig = plotting.joint_errors_all({label: logs[name] for name, label in RUN_LABELS.items()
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
        f"bad side of the paper's (times agree within a factor {TIME_FACTOR:g} either way);",
        "`not testable here` marks a claim no run of ours could contradict (the row says why).",
        "Figs. 17-19 are judged twice, in the two pairings of SMIC(sgn) with MSMIC(tanh) named",
        "in the rows: the same k for both, and each law at its own tuning.", "",
        "| where | the paper | measured | rule | verdict | why |",
        "|---|---|---|---|---|---|",
    ]
    for c in claim_rows:
        cells = (c.where, c.paper, c.measured, c.rule, c.verdict, c.reason)
        lines.append("| " + " | ".join(x.replace("|", "\\|") for x in cells) + " |")
    lines += ["", pairing_summary(claim_rows), "", "## Figures", ""]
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
        # Reused runs' files are read bounded and checked: a damaged one is one line naming it
        # and what to do (the runner reruns a run whose recorded files changed or went).
        try:
            m = {j.name: reading.read_json_limited(output / j.name / "metrics.json",
                                                   reading.MAX_TEXT_BYTES, "metrics file")
                 for j in jobs}
            logs = {j.name: reading.read_logs(output / j.name / "log.npz") for j in jobs}
        except reading.InputFileError as err:
            raise reading.InputFileError(
                f"{err}; rerun the same command to run that experiment again (a run whose "
                "files are gone or changed is rerun), or pass --force to rerun all") from err
        for p in PAIRINGS:
            disturbance_figure(logs, p, output / PAIRING_FIGURES[p.label])
        all_joints_figure(logs, output / "disturbance_all_joints.png",
                          m["disturbance_msmic_tanh"]["after_s"])
        rows = claims(m, logs, best_path_rms(DIAGRAMS.parent / "docs"))
        claims_json = {"claims": [dc.asdict(c) for c in rows], "summary": pairing_summary(rows)}
        results.save_json(output / "claims.json", claims_json)
        wall = time.perf_counter() - start
        results.write_text_atomic(output / "RESULTS.md",
                             write_results_md(rows, jobs, wall, command, figures=figures))
        docs_text = write_results_md(rows, jobs, wall, command, docs=True, figures=figures)
        if docs is not None:  # only over copies dualarm wrote there (base.docs_folder)
            contents = {copy: (output / rel).read_bytes() for rel, copy in copies}
            contents["RESULTS.md"] = docs_text.encode("utf-8")
            contents["claims.json"] = results.json_bytes(claims_json)
            docs_folder.write_copies(docs, contents, command)
    return output
