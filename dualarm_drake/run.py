"""One code path for ``dualarm run`` and ``scripts/*.py``: scenario -> output folder."""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

from dualarm_drake import io, metrics, plotting, stability
from dualarm_drake.diagram import make_diagram
from dualarm_drake.dynamics import DualArmModel
from dualarm_drake.graph import write_graph
from dualarm_drake.scenario import Scenario, dump_scenario
from dualarm_drake.simulate import Logs, simulate
from dualarm_drake.systems.sliding_mode import switching_gains

LABELS = {"msmic_tanh": "MSMIC(tanh)", "smic_sgn": "SMIC(sgn)", "ifc": "IFC",
          "gravity_compensation": "gravity compensation"}


def progress_bar(t: float, duration: float) -> None:
    """Write a one-line progress bar to stderr."""
    width = 30
    done = int(width * t / duration)
    sys.stderr.write(f"\r  [{'#' * done}{'.' * (width - done)}] t = {t:5.2f} / {duration:g} s")
    if t >= duration:
        sys.stderr.write("\n")
    sys.stderr.flush()


def experiment_kind(scenario: Scenario) -> str:
    """``circle`` (object transport), ``disturbance`` (joint sine) or ``hold``."""
    if scenario.controller == "gravity_compensation":
        return "hold"
    return "disturbance" if scenario.trajectory.kind == "joint_sine" else "circle"


def compute_metrics(scenario: Scenario, logs: Logs, lyapunov: dict | None = None) -> dict:
    """The metrics.json content for this scenario's experiment.

    ``lyapunov``: the summary of ``stability_analysis`` when the caller already has it.
    """
    out: dict = {
        "controller": scenario.controller,
        "experiment": experiment_kind(scenario),
        "complete": logs.complete,
        "stop_reason": logs.stop_reason,
        "wall_time_s": logs.wall_time_s,
        "duration_s": scenario.duration,
        "simulated_s": float(logs.t[-1]) if len(logs.t) else 0.0,
    }
    kind = out["experiment"]
    if len(logs.t) < 3:
        return out
    if "s" in logs:
        out.update(lyapunov if lyapunov is not None else stability_analysis(scenario, logs)[0])
    end = float(logs.t[-1])
    if kind == "circle":
        # Shortened runs (tests, --scenario_text) keep windows inside the log.
        out.update(metrics.circle_metrics(logs.arrays, after=min(0.5, 0.5 * end),
                                          transient=min(0.2, 0.25 * end)))
    elif kind == "disturbance":
        after = min(2.5, 0.5 * end)
        out.update(metrics.disturbance_metrics(logs.arrays, joint=scenario.trajectory.joint,
                                               after=after))
    return out


def stability_analysis(scenario: Scenario, logs: Logs) -> tuple[dict, dict | None]:
    """Section 4.3 along the run (MSMIC law only: eq. 32-37 are derived for it)."""
    out = {"V_max": float(np.max(logs["V"])), "V_end": float(logs["V"][-1])}
    law = "msmic_tanh" if scenario.controller == "ifc" else scenario.controller
    if law != "msmic_tanh":
        return out, None
    model = DualArmModel(scenario.station, scenario.model_error)
    q0 = np.concatenate([scenario.station.q_start_a, scenario.station.q_start_b])
    K = switching_gains(scenario.sliding_mode, law, model.evaluate(q0, np.zeros(14)).M)
    summary, series = stability.analyze(
        model, logs.arrays, K, scenario.sliding_mode.eta, scenario.sliding_mode.epsilon,
        scenario.control_period,
    )
    out.update({f"lyapunov_{k}": v for k, v in summary.items()})
    return out, series


def write_figures(
    scenario: Scenario, arrays: dict, folder: Path, lyapunov: dict | None = None
) -> list[Path]:
    """The paper's figures for this experiment, as PNGs in ``folder``."""
    kind = experiment_kind(scenario)
    label = LABELS.get(scenario.controller, scenario.controller)
    figs = {}
    if "F_A" in arrays:
        figs["wrist_forces"] = plotting.wrist_forces(arrays, f"{label}: sensed wrist forces")
    if kind == "circle":
        fig_no = {"ifc": "Fig. 8", "msmic_tanh": "Fig. 16"}.get(scenario.controller, "cf. Fig. 16")
        figs["internal_force"] = plotting.internal_force(
            arrays, f"{fig_no}: internal force, arm A, y axis ({label})")
        torque_a = "Fig. 9" if scenario.controller == "smic_sgn" else "Fig. 13"
        figs["torques_A"] = plotting.joint_torques(
            arrays, "A", f"{torque_a}: joint torques, arm A ({label})", zoom=(2.0, 2.5))
        figs["torques_B"] = plotting.joint_torques(
            arrays, "B", f"Fig. 14: joint torques, arm B ({label})", zoom=(2.0, 2.5))
        figs["positions_A"] = plotting.joint_positions(
            arrays, "A", f"Fig. 11: joint positions, arm A ({label})")
        figs["positions_B"] = plotting.joint_positions(
            arrays, "B", f"Fig. 12: joint positions, arm B ({label})")
        figs["object_path"] = plotting.object_path(
            arrays, f"Fig. 15: desired vs actual object path ({label})")
    elif kind == "disturbance":
        figs["disturbance"] = plotting.disturbance_tracking(
            {label: arrays}, joint=scenario.trajectory.joint,
            title=f"Figs. 17-19: disturbance test, joint {scenario.trajectory.joint % 7 + 1}"
            f" of arm {'AB'[scenario.trajectory.joint // 7]} ({label})")
    if lyapunov is not None:
        figs["lyapunov"] = plotting.lyapunov(
            lyapunov, scenario.sliding_mode.eta, scenario.sliding_mode.epsilon,
            f"Section 4.3: V = 1/2 s^T s and the eq. 37 bound ({label})")
    paths = []
    for name, fig in figs.items():
        path = folder / f"{name}.png"
        plotting.save(fig, path)
        paths.append(path)
    return paths


def run_to_folder(
    scenario: Scenario, output: str | Path, force: bool = False, progress: bool = True
) -> Path:
    """Simulate ``scenario`` and write log.npz, metrics.json, scenario.yaml, figures, graph."""
    output = Path(output)
    with io.output_folder(output, force=force) as tmp:
        io.write_text_atomic(tmp / "scenario.yaml", dump_scenario(scenario))
        io.save_json(tmp / "versions.json", io.package_versions())
        logs = simulate(scenario, progress=progress_bar if progress else None)
        io.save_logs(tmp / "log.npz", logs.arrays)
        summary, series = stability_analysis(scenario, logs) if "s" in logs else ({}, None)
        io.save_json(tmp / "metrics.json", compute_metrics(scenario, logs, summary))
        write_figures(scenario, logs.arrays, tmp, series)
        write_graph(make_diagram(scenario).diagram, tmp / "diagram")
    return output
