"""One code path for ``dualarm run`` and ``scripts/*.py``: scenario -> output folder."""

from __future__ import annotations

import sys
import warnings
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path

import numpy as np

from dualarm_drake.analysis import grasp_metrics, metrics, stability
from dualarm_drake.analysis.logs import derive_logs
from dualarm_drake.base import results
from dualarm_drake.laws.registry import label as law_label
from dualarm_drake.model import friction
from dualarm_drake.model.dynamics import DualArmModel
from dualarm_drake.report import plotting
from dualarm_drake.report.graph import write_graph
from dualarm_drake.report.render import render_run
from dualarm_drake.scenario.loading import dump_scenario
from dualarm_drake.scenario.schema import Scenario
from dualarm_drake.scenario.stochastic import offset_active, resolve
from dualarm_drake.simulation.diagram import make_diagram
from dualarm_drake.simulation.simulate import Logs, StopRequest, simulate
from dualarm_drake.station.initial import offset_start


class ProgressBar:
    """Run progress on stderr: on a terminal one bar redrawn in place; anywhere else (a log,
    CI, a batch job) a plain line every ``log_every_s`` simulated seconds and at the end."""

    def __init__(self, log_every_s: float = 2.0, stream=None) -> None:
        self.log_every_s = log_every_s
        self.stream = stream
        self._last = 0.0

    def __call__(self, t: float, duration: float) -> None:
        stream = self.stream if self.stream is not None else sys.stderr
        width = 30
        done = min(width, int(width * t / duration))
        if stream.isatty():
            stream.write(f"\r  [{'#' * done}{'.' * (width - done)}] t = {t:5.2f} / "
                         f"{duration:g} s")
            if t >= duration:
                stream.write("\n")
        else:
            if t < self._last:  # a new run in this process
                self._last = 0.0
            every = self.log_every_s
            if t >= duration or np.floor(t / every + 1e-9) > np.floor(self._last / every + 1e-9):
                stream.write(f"  t = {t:5.2f} / {duration:g} s ({100 * t / duration:3.0f} %)\n")
                self._last = t
        stream.flush()


progress_bar = ProgressBar()
"""What ``dualarm run`` shows while it simulates: ``progress_bar(t, duration)``."""


def experiment_kind(scenario: Scenario) -> str:
    """``circle`` (object transport), ``disturbance`` (joint sine) or ``hold``."""
    if not scenario.law.tracks:
        return "hold"
    return "disturbance" if scenario.trajectory.kind == "joint_sine" else "circle"


def compute_metrics(scenario: Scenario, logs: Logs, lyapunov: dict | None = None,
                    score: bool = True) -> dict:
    """The metrics.json content for this scenario's experiment.

    ``lyapunov``: the summary of ``stability_analysis`` when the caller already has it.
    A partial log (a run stopped by a guard) gets the metrics its samples allow: windows
    shrink with the run, and a metric that still cannot be computed (too few samples,
    non-finite values) is reported under ``metrics_error`` instead of failing the run.
    ``score=False``: only the run's state (samples, stop), for an interrupted run.
    """
    out: dict = {
        "controller": scenario.law.name,
        "experiment": experiment_kind(scenario),
        "complete": logs.complete,
        "stop_reason": logs.stop_reason,
        "stopped_by": logs.stopped_by,
        "stop_time_s": logs.stop_time_s,
        "wall_time_s": logs.wall_time_s,
        "duration_s": scenario.duration,
        "samples": len(logs.t),
        "simulated_s": float(logs.t[-1]) if len(logs.t) else 0.0,
    }
    kind = out["experiment"]
    if not score:
        out["metrics_error"] = (f"not scored: interrupted after over {SCORED_PARTIAL_SAMPLES} "
                                "samples (the raw log is kept; a rerun scores it)")
        return out
    if len(logs.t) < 3:
        if len(logs.t) or not logs.complete:
            out["metrics_error"] = f"only {len(logs.t)} samples logged"
        return out
    errors = []
    try:
        if "s" in logs:
            out.update(lyapunov if lyapunov is not None
                       else stability_analysis(scenario, logs)[0])
        end = float(logs.t[-1])
        if kind == "circle":
            # Shortened runs (tests, --scenario_text) keep windows inside the log.
            out.update(metrics.circle_metrics(logs.arrays, after=min(0.5, 0.5 * end),
                                              transient=min(0.2, 0.25 * end)))
            if "F_eI_true" in logs:  # a noisy sensor: score the true squeeze too
                true = dict(logs.arrays, F_eI=logs["F_eI_true"])
                out.update({f"true_{k}": v
                            for k, v in metrics.internal_force_metrics(true).items()})
            if "p_obj_d" in logs:  # the tools' Cartesian error, what the law tracks
                _, p_tool, p_tool_d = tool_tracking(scenario, logs.arrays)
                err = 1e3 * np.linalg.norm(p_tool_d - p_tool, axis=2)
                out["tool_pos_err_rms_mm"] = float(np.sqrt(np.mean(err ** 2)))
                out["tool_pos_err_max_mm"] = float(err.max())
        elif kind == "disturbance":
            after = min(2.5, 0.5 * end)
            out.update(metrics.disturbance_metrics(
                logs.arrays, joint=scenario.trajectory.joint, after=after))
        if "pad_force" in logs:  # station.grasp: friction
            out.update(friction.squeeze_threshold(scenario))
            out.update(grasp_metrics.friction_grasp_metrics(
                logs.arrays, scenario.station.friction.mu_dynamic,
                scenario.guards.max_grasp_slip_m, after=min(1.0, 0.5 * end)))
    except (ValueError, ArithmeticError, IndexError) as err:
        if logs.complete:
            raise  # a complete log must score; anything else is a bug to see
        errors.append(f"{type(err).__name__}: {err}")
    if errors:
        out["metrics_error"] = "; ".join(errors)
    return out


def json_safe(value):
    """``value`` with every non-finite float replaced by None (JSON has no NaN or inf)."""
    if isinstance(value, dict):
        return {k: json_safe(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [json_safe(v) for v in value]
    if isinstance(value, float | np.floating) and not np.isfinite(value):
        return None
    return value


def stability_analysis(scenario: Scenario, logs: Logs) -> tuple[dict, dict | None]:
    """Section 4.3 along the run (eq. 29's laws only: eq. 32-37 are derived for it)."""
    out = {"V_max": float(np.max(logs["V"])), "V_end": float(logs["V"][-1])}
    law = scenario.law
    if not law.lyapunov:
        return out, None
    model = DualArmModel(scenario.station, scenario.model_error)
    q0 = np.concatenate([scenario.station.q_start_a, scenario.station.q_start_b])
    K = law.switching_gains(scenario.controller, model.evaluate(q0, np.zeros(len(q0))).M)
    summary, series = stability.analyze(
        model, logs.arrays, K, scenario.controller.eta, scenario.controller.epsilon,
        scenario.control_period,
    )
    out.update({f"lyapunov_{k}": v for k, v in summary.items()})
    return out, series


def tool_tracking(scenario: Scenario, arrays: dict, every: int = 10
                  ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(t, p_tool, p_tool_d) of a circle run, every ``every``-th sample: the tools' positions
    by forward kinematics of the logged q, and the desired ones of eq. 17 (the object's
    desired position plus each tool's fixed offset from it; the circle keeps R_o constant)."""
    model = DualArmModel(scenario.station, with_payload=False)
    q = np.asarray(arrays["q"])[::every]
    p = np.empty((len(q), 2, 3))
    for k, qk in enumerate(q):
        model.set_state(qk, np.zeros(len(qk)))
        p[k] = model.kinematics()[0]
    q_start = np.concatenate([scenario.station.q_start_a, scenario.station.q_start_b])
    model.set_state(q_start, np.zeros(len(q_start)))
    offset = model.kinematics()[0] - np.asarray(arrays["p_obj_d"])[0]
    p_d = np.asarray(arrays["p_obj_d"])[::every, None, :] + offset[None]
    return np.asarray(arrays["t"])[::every], p, p_d


def write_figures(
    scenario: Scenario, arrays: dict, folder: Path, lyapunov: dict | None = None,
    failed: list[str] | None = None, note: str = "",
) -> list[Path]:
    """The paper's figures for this experiment, as PNGs in ``folder``.

    ``failed`` (if given) collects ``name: error`` for each figure a partial log cannot
    draw (too few samples); with ``failed=None`` such an error propagates. ``note`` is added
    to every title (a stopped run's "stopped at ... s").
    """
    kind = experiment_kind(scenario)
    label = scenario.law.label + (f"; {note}" if note else "")
    figs: dict[str, Callable[[], object]] = {}
    if "F_A" in arrays:
        figs["wrist_forces"] = lambda: plotting.wrist_forces(
            arrays, f"{label}: sensed wrist forces")
    if kind == "circle":
        figures = scenario.law.figures
        fig_no = figures.get("internal_force", "cf. Fig. 16")
        torque_a = figures.get("torques_A", "cf. Fig. 13")
        figs["internal_force"] = lambda: plotting.internal_force(
            arrays, f"{fig_no}: internal force, arm A, y axis ({label})")
        figs["torques_A"] = lambda: plotting.joint_torques(
            arrays, "A", f"{torque_a}: joint torques, arm A ({label})", zoom=(2.0, 2.5))
        figs["torques_B"] = lambda: plotting.joint_torques(
            arrays, "B", f"Fig. 14: joint torques, arm B ({label})", zoom=(2.0, 2.5))
        figs["positions_A"] = lambda: plotting.joint_positions(
            arrays, "A", f"Fig. 11: joint positions, arm A ({label})")
        figs["positions_B"] = lambda: plotting.joint_positions(
            arrays, "B", f"Fig. 12: joint positions, arm B ({label})")
        figs["object_path"] = lambda: plotting.object_path(
            arrays, f"Fig. 15: desired vs actual object path ({label})")
        if "p_obj_d" in arrays:
            figs["cartesian_tracking"] = lambda: plotting.cartesian_tracking(
                *tool_tracking(scenario, arrays),
                f"Beside Figs. 11-12: tool position error, what the law tracks ({label})")
    elif kind == "disturbance":
        figs["disturbance"] = lambda: plotting.disturbance_tracking(
            {label: arrays}, joint=scenario.trajectory.joint,
            title=f"Figs. 17-19: disturbance test, joint {scenario.trajectory.joint % 7 + 1}"
            f" of arm {'AB'[scenario.trajectory.joint // 7]} ({label})")
    if "slip_A" in arrays:
        figs["grasp_slip"] = lambda: plotting.grasp_slip(
            arrays, scenario.station.friction.mu_dynamic, f"Friction grasp: slip, squeeze "
            f"and friction use ({label})")
    if lyapunov is not None:
        figs["lyapunov"] = lambda: plotting.lyapunov(
            lyapunov, scenario.controller.eta, scenario.controller.epsilon,
            f"Section 4.3: V = 1/2 s^T s and the eq. 37 bound ({label})")
    paths = []
    for name, make in figs.items():
        path = folder / f"{name}.png"
        try:
            plotting.save(make(), path)
        except (ValueError, ArithmeticError, IndexError) as err:
            if failed is None:
                raise
            failed.append(f"{name}: {type(err).__name__}: {err}")
            continue
        paths.append(path)
    return paths


def write_snapshots(folder: Path) -> Path | None:
    """The Fig. 10 strip of the run in ``folder`` (``render.render_run``). A picture that
    cannot be drawn does not lose the run: the reason is printed and None returned."""

    try:
        return render_run(folder).paths[0]
    except (RuntimeError, ValueError, OSError) as err:
        sys.stderr.write(f"dualarm: warning: snapshots not rendered: {err}\n")
        return None


def summary_lines(metrics: dict, folder: Path) -> list[str]:
    """The few headline lines ``dualarm run`` ends with: the result, then the folder."""
    label = law_label(metrics.get("controller", "?"))
    kind = metrics.get("experiment", "")
    head = (f"{label} {kind}: {metrics.get('simulated_s', 0):.4g} s simulated in "
            f"{metrics.get('wall_time_s', 0):.1f} s wall, ")
    head += "complete" if metrics.get("complete", True) else (
        f"STOPPED: {metrics.get('stop_reason', '')}")
    lines = [head]

    def mm(key: str) -> str:
        value = metrics.get(key)
        return "-" if value is None else f"{1e3 * value:.3g} mm"

    def num(key: str) -> str:  # a partial log's metric may be None (not computable)
        value = metrics.get(key)
        return "-" if value is None else f"{value:.3g}"

    if "pos_err_rms_m" in metrics:
        lines.append(f"  object position error: RMS {mm('pos_err_rms_m')}, "
                     f"max {mm('pos_err_max_m')}")
    if "fI_target_N" in metrics:
        settle = metrics.get("fI_settling_time_s")
        lines.append(f"  internal force: within 5 % of {metrics['fI_target_N']:g} N "
                     + ("never" if settle is None else f"from t = {settle:.3g} s")
                     + f" (final {num('fI_final_N')} N)")
    if "q_err_rms_after_rad" in metrics:
        lines.append(f"  tracked joint error after {metrics.get('after_s') or 0:g} s: RMS "
                     f"{num('q_err_rms_after_rad')} rad, max {num('q_err_max_after_rad')} rad")
    if "dtau_max_Nm_max" in metrics:
        lines.append(f"  largest tick-to-tick torque step after "
                     f"{metrics.get('transient_s') or 0:g} s: {num('dtau_max_Nm_max')} N m")
    if metrics.get("metrics_error"):
        lines.append(f"  not computed: {metrics['metrics_error']}")
    lines.append(f"wrote {folder}")
    return lines


def run_to_folder(
    scenario: Scenario,
    output: str | Path,
    force: bool = False,
    progress: bool = True,
    figures: bool = True,
    allow_unstable: bool = False,
    should_stop: StopRequest | None = None,
    render: bool = False,
    controller_path: str = "auto",
) -> Path:
    """Simulate ``scenario`` and write log.npz, metrics.json, scenario.yaml, figures, graph.

    Everything is written into a temporary sibling folder renamed to ``output`` at the end
    (``results.output_folder``); an existing ``output`` is refused unless ``force``. A run stopped
    by a guard or a solver error is still written, as a readable partial result:
    ``metrics.json`` says ``complete: false`` with ``stop_reason``, the log holds every sample
    up to the stop, and the figures the partial log can draw are drawn. ``figures=False``
    (sweeps) skips the PNGs and the diagram export, which cost more than a short run.

    ``should_stop`` (``simulate``'s stop request, e.g. an ``interrupt.StopOnSignal``) ends
    the run at the current step; the result is then written the same way, with
    ``stopped_by: interrupted``. Its ``versions.json`` is the marker of ``results.output_folder``.
    ``render`` also draws the Fig. 10 snapshots (``snapshots.png``, ``write_snapshots``).
    ``controller_path``: ``simulate``'s (the logs are the same on every path; metrics.json
    says which ran).
    """
    output = Path(output)
    # Distributions drawn here, so scenario.yaml holds the numbers that ran (a replay).
    scenario = resolve(scenario)
    if offset_active(scenario):  # an offset the grasp cannot follow: refused, nothing written
        offset_start(scenario)
    with results.output_folder(output, force=force) as tmp:
        results.write_text_atomic(tmp / "scenario.yaml", dump_scenario(scenario))
        logs = simulate(scenario, progress=progress_bar if progress else None,
                        allow_unstable=allow_unstable, should_stop=should_stop,
                        controller_path=controller_path)
        if not quick_partial(logs):
            derive_logs(logs)
        if progress and not logs.complete:
            sys.stderr.write("\n")
        with quiet_if(not logs.complete):
            write_result(scenario, logs, tmp, figures)
        if render and not quick_partial(logs):
            write_snapshots(tmp)
    return output


SCORED_PARTIAL_SAMPLES = 10_000
"""The longest log an interrupted run still scores and draws (10 s at 1 kHz, the paper's
experiments: a few seconds of work). A signal asks for a quick end (a batch scheduler kills
30 s after SIGTERM), and scoring, figures and snapshots take time that grows with the log, so
a longer interrupted run writes its raw log and its state only (docs/usage.md, "Input
bounds", has the measured time); a rerun scores it."""


def quick_partial(logs: Logs) -> bool:
    """Whether the result of ``logs`` is written quickly: the raw log and the run's state,
    without derived arrays, scores, figures or snapshots (``SCORED_PARTIAL_SAMPLES``)."""
    return logs.stopped_by == "interrupted" and len(logs.t) > SCORED_PARTIAL_SAMPLES


@contextmanager
def quiet_if(partial: bool) -> Iterator[None]:
    """Silence numpy's and matplotlib's warnings while scoring and drawing a partial log: a
    diverged run's infinities warn in every mean and axis, and the stop reason already says
    what happened (what cannot be computed is listed in metrics.json)."""
    if not partial:
        yield
        return
    with warnings.catch_warnings(), np.errstate(all="ignore"):
        warnings.simplefilter("ignore")
        yield


def write_result(scenario: Scenario, logs: Logs, tmp: Path, figures: bool = True,
                 diagram=None, extra: dict | None = None) -> None:
    """log.npz, metrics.json, the figures and the diagram of a (possibly partial) run.

    ``diagram``: the Diagram to export (default: ``make_diagram``'s of ``scenario``);
    ``extra``: more metrics.json entries (the LCM controller's link statistics)."""
    results.save_logs(tmp / "log.npz", logs.arrays)
    if quick_partial(logs):
        result = compute_metrics(scenario, logs, {}, score=False)
        result["controller_path"] = logs.controller_path
        result.update(extra or {})
        results.save_json(tmp / "metrics.json", json_safe(result))
        return
    summary, series = {}, None
    problems: list[str] = []
    if "s" in logs and len(logs.t) >= 3:
        try:
            summary, series = stability_analysis(scenario, logs)
        except (ValueError, ArithmeticError, IndexError) as err:
            if logs.complete:
                raise
            problems.append(f"stability: {type(err).__name__}: {err}")
    result = compute_metrics(scenario, logs, summary)
    result["controller_path"] = logs.controller_path
    figures_failed: list[str] = []
    note = "" if logs.complete else f"stopped at {logs.stop_time_s:.4g} s"
    if figures:
        write_figures(scenario, logs.arrays, tmp, series,
                      failed=None if logs.complete else figures_failed, note=note)
    if figures_failed:
        result["figures_not_drawn"] = figures_failed
    if "metrics_error" in result:
        problems.append(result["metrics_error"])
    if problems:
        result["metrics_error"] = "; ".join(problems)
    result.update(extra or {})
    results.save_json(tmp / "metrics.json", json_safe(result))
    if figures:
        if diagram is None:  # the diagram that ran
            diagram = make_diagram(scenario, logs.controller_path).diagram
        write_graph(diagram, tmp / "diagram")
