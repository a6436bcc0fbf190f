"""dualarm_drake.report.plotting: each paper figure renders synthetic logs to a non-trivial PNG."""

from __future__ import annotations

import re

import matplotlib.pyplot as plt
import numpy as np
import pytest
from matplotlib.figure import Figure

from dualarm_drake.report import plotting

UNITS = re.compile(r"\[[^\]]+\]")


def synthetic_log(duration: float = 2.0, dt: float = 1e-3, seed: int = 0) -> dict:
    """A plausible circle-transport log: circle path, joint sines, noisy torques, F_eI rise."""
    rng = np.random.default_rng(seed)
    t = np.arange(round(duration / dt)) * dt
    n = t.size
    s = t / duration
    theta = 2 * np.pi * (10 * s**3 - 15 * s**4 + 6 * s**5)
    p_d = np.column_stack([0.2 * np.cos(theta), 0.2 * np.sin(theta), np.full(n, 0.8)])
    p = p_d + 1e-3 * np.exp(-t / 0.3)[:, None] * np.array([1.0, -0.5, 0.2])
    q0 = np.array([1.61, -0.61, -0.56, -1.85, -2.28, -0.56, 0.46])
    q0 = np.concatenate([q0, q0 * [-1, 1, -1, 1, -1, 1, -1]])
    q_d = q0 + 0.2 * np.sin(2 * np.pi * t / duration)[:, None]
    q = q_d + 0.01 * np.exp(-t / 0.2)[:, None]
    tau = 20 * np.cos(t)[:, None] * np.linspace(1, 0.2, 14) + 0.3 * rng.standard_normal((n, 14))
    F_eId = np.zeros((n, 12))
    F_eId[:, 1], F_eId[:, 7] = 15.0, -15.0
    F_eI = np.zeros((n, 12))
    F_eI[:, 1] = 15 * (1 - np.exp(-t / 0.3))
    F_eI[:, 7] = -F_eI[:, 1]
    return {
        "t": t,
        "q": q,
        "v": np.gradient(q, dt, axis=0),
        "tau": tau,
        "q_d": q_d,
        "v_d": np.gradient(q_d, dt, axis=0),
        "p_obj": p,
        "p_obj_d": p_d,
        "rot_err": 1e-3 * np.exp(-t)[:, None] * np.ones((n, 3)),
        "F_A": np.zeros((n, 6)),
        "F_B": np.zeros((n, 6)),
        "F_eI": F_eI,
        "F_eId": F_eId,
    }


@pytest.fixture(scope="module")
def log():
    return synthetic_log()


@pytest.fixture(autouse=True)
def _close_figures():
    yield
    plt.close("all")


def _disturbance_logs() -> dict[str, dict]:
    out = {}
    for name, chatter in (("SMIC(sgn)", 20.0), ("MSMIC(tanh)", 0.0)):
        a = synthetic_log(seed=1)
        t = a["t"]
        a["q_d"][:, 1], a["v_d"][:, 1] = np.sin(t), np.cos(t)
        a["q"][:, 1] = np.sin(t) - 0.02 * np.exp(-t)
        a["v"][:, 1] = np.cos(t) + 0.02 * np.exp(-t)
        a["tau"][:, 1] += chatter * np.sign(np.sin(2 * np.pi * 40 * t))
        out[name] = a
    return out


CASES = {
    "internal_force_fig16": (lambda a: plotting.internal_force(a), "Fig. 16", 1),
    "internal_force_fig8": (
        lambda a: plotting.internal_force(a, "Fig. 8: IFC internal force"),
        "Fig. 8",
        1,
    ),
    "joint_torques_fig13": (
        lambda a: plotting.joint_torques(a, "A", zoom=(1.0, 1.2)),
        "Fig. 13",
        2,
    ),
    "joint_torques_fig14": (lambda a: plotting.joint_torques(a, "B"), "Fig. 14", 2),
    "joint_torques_fig9": (
        lambda a: plotting.joint_torques(a, "A", "Fig. 9: SMIC(sgn) joint torques, arm A"),
        "Fig. 9",
        2,
    ),
    "joint_positions_fig11": (lambda a: plotting.joint_positions(a, "A"), "Fig. 11", 2),
    "joint_positions_fig12": (lambda a: plotting.joint_positions(a, "B"), "Fig. 12", 2),
    "object_path_fig15": (lambda a: plotting.object_path(a), "Fig. 15", 3),
    "disturbance_figs17_19": (
        lambda a: plotting.disturbance_tracking(_disturbance_logs(), joint=1),
        "Figs. 17-19",
        5,
    ),
}


@pytest.mark.parametrize("name", list(CASES))
def test_figure_renders_with_title_and_units(name, log, tmp_path):
    make, fig_number, n_labelled = CASES[name]
    fig = make(log)
    assert isinstance(fig, Figure)
    assert fig_number in fig.get_suptitle()
    ylabels = [ax.get_ylabel() for ax in fig.axes if ax.get_ylabel()]
    xlabels = [ax.get_xlabel() for ax in fig.axes if ax.get_xlabel()]
    assert len(ylabels) >= n_labelled, ylabels
    assert xlabels
    assert all(UNITS.search(label) for label in ylabels + xlabels), (ylabels, xlabels)
    assert any(ax.get_legend() is not None for ax in fig.axes)
    width_px = fig.get_figwidth() * 120
    assert 780 <= width_px <= 1000  # readable at ~800 px
    path = tmp_path / f"{name}.png"
    plotting.save(fig, path)
    assert path.exists() and path.stat().st_size > 10_000


def test_desired_drawn_beside_actual(log):
    fig = plotting.joint_positions(log, "A")
    labels = [line.get_label() for line in fig.axes[0].lines]
    assert any("desired" in lab for lab in labels) and len(labels) == 6
    fig = plotting.object_path(log)
    assert {"desired", "actual"} <= {line.get_label() for line in fig.axes[0].lines}
    assert fig.axes[0].get_aspect() == 1.0


def test_internal_force_marks_settling(log):
    fig = plotting.internal_force(log)
    labels = [t.get_text() for t in fig.axes[0].get_legend().get_texts()]
    assert any(lab.startswith("settled at") for lab in labels)
    assert any("5 % band" in lab for lab in labels)


def test_disturbance_default_title_names_the_joint(log):
    fig = plotting.disturbance_tracking({"MSMIC(tanh)": log}, joint=8)
    assert fig.get_suptitle() == "Figs. 17-19: disturbance test, joint 2 of arm B"


def test_object_path_without_rot_err(log, tmp_path):
    a = {k: v for k, v in log.items() if k != "rot_err"}
    fig = plotting.object_path(a)
    assert len(fig.axes) == 2
    plotting.save(fig, tmp_path / "path.png")


def test_bad_input(log):
    with pytest.raises(ValueError, match="arm must be"):
        plotting.joint_torques(log, "C")
    with pytest.raises(ValueError, match="component must be"):
        plotting.internal_force(log, component=12)
    with pytest.raises(ValueError, match="joint must be"):
        plotting.disturbance_tracking({"x": log}, joint=-1)
    with pytest.raises(ValueError, match="empty"):
        plotting.disturbance_tracking({})
    bad = dict(log)
    del bad["F_eId"]
    with pytest.raises(ValueError, match="'F_eId'"):
        plotting.internal_force(bad)


def test_wrist_forces_kept(log, tmp_path):
    path = tmp_path / "wrist.png"
    plotting.save(plotting.wrist_forces(log, "wrist forces"), path)
    assert path.stat().st_size > 10_000


def test_cartesian_tracking_and_all_joint_errors(tmp_path):
    """The figures beside Figs. 11-12 and of every joint in the disturbance test render, and
    a bad shape is an error that names the arrays."""
    log = synthetic_log()
    t = log["t"]
    p_d = np.stack([log["p_obj_d"] - [0, 0.0765, 0], log["p_obj_d"] + [0, 0.0765, 0]], axis=1)
    fig = plotting.cartesian_tracking(t, p_d + 1e-3, p_d)
    assert len(fig.axes) == 2
    plotting.save(fig, tmp_path / "cartesian.png")
    assert (tmp_path / "cartesian.png").stat().st_size > 10_000
    with pytest.raises(ValueError, match="p_tool and p_tool_d must be"):
        plotting.cartesian_tracking(t, p_d[:, 0], p_d)
    fig = plotting.joint_errors_all({"a": log, "b": log}, after=1.0)
    assert len(fig.axes) == 4
    plotting.save(fig, tmp_path / "joints.png")
    assert (tmp_path / "joints.png").stat().st_size > 10_000


# --- layout: fixed margins (plotting._finish) must hold what each figure draws ---------------


def _groups(fig: Figure, renderer) -> list:
    """Per grid cell, the union of its axes' tight boxes (an axes and its twins share one)."""
    from matplotlib.transforms import Bbox

    cells: dict[tuple, list] = {}
    for ax in fig.axes:
        cells.setdefault(tuple(np.round(ax.get_position().bounds, 6)), []).append(
            ax.get_tightbbox(renderer))
    return [Bbox.union(boxes) for boxes in cells.values()]


def layout_problems(fig: Figure, tol_px: float = 1.0) -> list[str]:
    """What a reader would see as broken: an axes' tick labels, labels, title or legend (its
    tight box, as matplotlib's own layout measures it) off the canvas or over another
    cell's, the figure title off the canvas or over an axes."""
    fig.canvas.draw()
    renderer = fig.canvas.get_renderer()
    canvas = fig.bbox
    cells = _groups(fig, renderer)
    title = fig._suptitle
    boxes = [("axes", c) for c in cells]
    if title is not None and title.get_text():
        boxes.append(("title", title.get_window_extent(renderer)))
    problems = []
    for what, box in boxes:
        if (box.x0 < canvas.x0 - tol_px or box.y0 < canvas.y0 - tol_px
                or box.x1 > canvas.x1 + tol_px or box.y1 > canvas.y1 + tol_px):
            problems.append(f"{what} off the canvas: {np.round(box.bounds)}")
    for i, (what_a, a) in enumerate(boxes):
        for what_b, b in boxes[i + 1:]:
            w = min(a.x1, b.x1) - max(a.x0, b.x0)
            h = min(a.y1, b.y1) - max(a.y0, b.y0)
            if w > tol_px and h > tol_px:
                problems.append(f"{what_a} and {what_b} overlap by {w:.0f} x {h:.0f} px: "
                                f"{np.round(a.bounds)} {np.round(b.bounds)}")
    return problems


def _grasp_log(scale: float) -> dict:
    """Slip growing to 0.1 mm (times ``scale``), pads pressing 15 N along +-y with friction."""
    n = synthetic_log()["t"].size
    ramp = np.linspace(0, 1, n)[:, None]
    normal = np.tile([0.0, 1.0, 0.0, 0.0, -1.0, 0.0], (n, 1))
    out = {"pad_normal": normal, "pad_force": 15 * normal + scale * ramp * [1, 0, 2, 1, 0, 2]}
    for arm in "AB":
        out[f"slip_{arm}"] = scale * 1e-4 * ramp * np.ones((n, 3))
        out[f"slip_rot_{arm}"] = scale * 1e-3 * ramp * np.ones((n, 3))
    return out


def _all_figures(log: dict) -> dict:
    t = log["t"]
    p_d = np.stack([log["p_obj_d"] - [0, 0.0765, 0], log["p_obj_d"] + [0, 0.0765, 0]], axis=1)
    series = {"t": t, "V": np.exp(-t) + 1e-9, "assumption_holds": t > 0.1}
    figs = {name: (lambda make=make: make(log)) for name, (make, _, _) in CASES.items()}
    figs.update({
        "wrist_forces": lambda: plotting.wrist_forces(log, "sensed wrist forces"),
        "cartesian_tracking": lambda: plotting.cartesian_tracking(t, p_d + 1e-3, p_d, "tools"),
        "joint_errors_all": lambda: plotting.joint_errors_all(
            {"SMIC(sgn)": log, "SMIC(sgn), k = 5": log, "MSMIC(tanh)": log}, after=1.0),
        "lyapunov": lambda: plotting.lyapunov(series, 5.0, 0.5, "Section 4.3"),
        "grasp_slip": lambda: plotting.grasp_slip(log, 0.8, "slip"),
        "grasp_comparison": lambda: plotting.grasp_comparison(
            {"MSMIC(tanh)": log, "SMIC(sgn)": log}, 0.8, "grasp"),
    })
    return figs


@pytest.mark.parametrize("scale", [1.0, 1e3, 1e-3])
def test_fixed_margins_hold_every_figure(scale):
    """Every figure a run or the report draws, with its data as logged and 1000 times larger
    or smaller (longer tick labels): no text leaves the canvas, no two axes' labels, ticks or
    legends overlap, the title clears the axes."""
    log = {k: (v if k == "t" else scale * v) for k, v in synthetic_log().items()}
    log.update(_grasp_log(scale))
    bad = {}
    for name, make in _all_figures(log).items():
        fig = make()
        problems = layout_problems(fig)
        plt.close(fig)
        if problems:
            bad[name] = problems[:3]
    assert not bad, bad
