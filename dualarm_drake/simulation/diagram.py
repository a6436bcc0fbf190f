"""The whole diagram for a scenario (docs/DESIGN.md §1): station, controller and loggers.

As Drake's ``examples/hardware_sim``: the station (``station.make_station``) and the
controller (``control.controller.make_controller``) are Diagrams with named ports, connected
here, beside a ``loggers`` Diagram of VectorLogSinks. Deriving arrays from the logs (slip,
orientation error, the desired path) is ``analysis.logs``'s.
"""

from __future__ import annotations

import dataclasses as dc
import typing

import numpy as np
from pydrake.systems.framework import Diagram, DiagramBuilder
from pydrake.systems.primitives import VectorLogSink

from dualarm_drake.control import kernels
from dualarm_drake.control.controller import (
    Controller,
    make_controller,
    wrist_sensing,
)
from dualarm_drake.control.fused import tick_slices
from dualarm_drake.model import friction
from dualarm_drake.model.dynamics import DualArmModel
from dualarm_drake.robot.layouts import N_ARM, N_WRENCH, SENSING, layouts_for
from dualarm_drake.scenario.schema import Scenario
from dualarm_drake.scenario.stochastic import noise_active, resolve
from dualarm_drake.station.initial import set_initial_offset
from dualarm_drake.station.noise import set_random_state
from dualarm_drake.station.pads import PAD_CONTACT_SPLIT
from dualarm_drake.station.station import Station, make_station


@dc.dataclass
class DualArmDiagram:
    """The built diagram with handles to its parts and loggers.

    ``loggers`` are by stream name what ``read_arrays`` reads (``FindLog``): Drake
    VectorLogSinks (in the ``loggers`` sub-Diagram), or the fused tick's own log's streams
    (``fused.TickLog``: the plant state and the tick's fields, where the tick runs at the
    plant step); ``columns`` says which log array (``log.npz`` name) is which columns of
    which stream, so a few streams carry most arrays without per-tick Python.
    """

    diagram: Diagram
    station: Station
    model: DualArmModel
    loggers: dict[str, VectorLogSink | typing.Any]
    columns: dict[str, tuple[str, np.ndarray]]
    object_motion: typing.Callable | None = None
    """t -> desired object (p, v, a): ``p_obj_d`` is computed from it, not logged."""
    scenario: Scenario | None = None
    """The resolved scenario it was built from (every distribution drawn)."""
    constants: dict[str, np.ndarray] = dc.field(default_factory=dict)
    """Log arrays that are constant (``F_eId``): one row, repeated for every sample by
    ``read_logs`` instead of a logger writing the same values every tick."""
    controller: Controller | None = None
    logger_diagram: Diagram | None = None

    @property
    def station_diagram(self) -> Diagram:
        """The station Diagram (``make_station``)."""
        return self.station.diagram

    @property
    def controller_diagram(self) -> Diagram:
        """The controller Diagram (``make_controller``)."""
        return self.controller.diagram

    def prepare_context(self, root_context) -> None:
        """Seeded random state and offset start (``prepare_context``); no-op without a
        scenario."""
        if self.scenario is not None:
            prepare_context(self.station, self.scenario, root_context)

    def read_logs(self, context) -> dict[str, np.ndarray]:
        """Every logged array, N x k (``t`` is N), from the loggers in ``context``: the raw
        logs (``analysis.logs.derived_arrays`` adds what is computed from them)."""
        return read_arrays(self.loggers, self.columns, self.constants, context)


def prepare_context(station: Station, scenario: Scenario, root_context) -> None:
    """The seeded sensor noise and the offset start of ``scenario`` in the context of any
    diagram that holds ``station`` (``stochastic``, ``station.initial``)."""
    set_random_state(station.diagram, scenario, root_context)
    set_initial_offset(station, scenario, root_context)


def read_arrays(loggers: dict[str, VectorLogSink], columns: dict[str, tuple[str, np.ndarray]],
                constants: dict[str, np.ndarray], context) -> dict[str, np.ndarray]:
    """The log arrays of ``add_loggers``' sinks in ``context`` (``t`` first), each constant
    row repeated for every sample."""
    data = {name: logger.FindLog(context) for name, logger in loggers.items()}
    first = next(iter(data.values()))
    arrays = {"t": np.array(first.sample_times())}
    for name, (stream, cols) in columns.items():
        arrays[name] = np.array(data[stream].data()[cols].T)
    for name, row in constants.items():
        arrays[name] = np.tile(row, (len(arrays["t"]), 1))
    return arrays


SENSING_SPLIT = {name: SENSING.index(name) for name in ("F_A", "F_B", "F_eI")}
"""The log arrays of the sensing ``bundle``'s columns."""


def held_split(n_arm: int = N_ARM) -> dict[str, np.ndarray]:
    """The log arrays of the law's ``held`` port's columns (``layouts.HELD``) for arms of
    ``n_arm`` joints."""
    return layouts_for(n_arm).HELD.split()


def state_split(station: Station) -> dict[str, np.ndarray]:
    """The log arrays of the plant state's columns: q, v (the arms'), and with the cube its
    quaternion ``quat_obj`` and position ``p_obj``."""
    nq = station.plant.num_positions()
    split = {"q": station.q_index, "v": nq + station.v_index}
    if station.object_body is not None:
        start = station.object_body.floating_positions_start()
        split["quat_obj"] = np.arange(start, start + 4)  # also gives rot_err
        split["p_obj"] = np.arange(start + 4, start + 7)
    return split


def add_loggers(builder: DiagramBuilder, streams: list, period: float
                ) -> tuple[Diagram, dict[str, VectorLogSink], dict[str, tuple[str, np.ndarray]]]:
    """``make_loggers`` for ``streams`` [(stream, output port, {array: columns} or None)],
    added to ``builder`` and connected; returns the loggers' Diagram, its sinks and the
    columns map (array -> (stream, columns)) ``read_arrays`` reads."""
    logger_diagram, loggers = make_loggers(
        {stream: port.size() for stream, port, _ in streams}, period)
    logs = builder.AddSystem(logger_diagram)
    columns: dict[str, tuple[str, np.ndarray]] = {}
    for stream, port, split in streams:
        builder.Connect(port, logs.GetInputPort(stream))
        for array, cols in (split or {stream: np.arange(port.size())}).items():
            columns[array] = (stream, np.asarray(cols))
    return logger_diagram, loggers, columns


def make_loggers(streams: dict[str, int], period: float, name: str = "loggers"
                 ) -> tuple[Diagram, dict[str, VectorLogSink]]:
    """A Diagram of one VectorLogSink (sampling every ``period``) per stream name -> size,
    each behind an exported input of the stream's name; the sinks are named ``log_<name>``.

    .. pydrake_system::

        name: loggers
        input_ports:
        - <one per stream, e.g. plant_state, sensing, held, tau>
    """
    builder = DiagramBuilder()
    sinks = {}
    for stream, size in streams.items():
        sink = builder.AddNamedSystem(f"log_{stream}", VectorLogSink(size, period))
        builder.ExportInput(sink.get_input_port(), stream)
        sinks[stream] = sink
    diagram = builder.Build()
    diagram.set_name(name)
    return diagram, sinks


def ticks_at_plant_step(scenario: Scenario) -> bool:
    """Whether the control period is the plant step (the controller ticks at offset 0,
    where the loggers sample: ``fused.TickLog`` applies)."""
    # Exactly: the tick's, the plant's and the loggers' events must fall at the same times.
    return scenario.control_period == scenario.station.plant_config.time_step


def scenario_station(scenario: Scenario) -> Station:
    """``make_station`` for a resolved ``scenario``: its squeeze, disturbance, sensor noise
    (when any is active) and control delay."""
    dist = scenario.disturbance
    noisy = scenario.station.with_object and noise_active(scenario)
    return make_station(
        scenario.station, friction.desired_squeeze(scenario),
        control_period=scenario.control_period, disturbance=dist if dist.enabled else None,
        sensor_noise=scenario.sensor_noise if noisy else None,
        control_delay_ticks=scenario.control_delay_ticks)


def make_diagram(scenario: Scenario, controller_path: str = "auto") -> DualArmDiagram:
    """Build the station, the controller and the loggers, and connect them.

    Distributions in ``scenario`` are drawn first (``stochastic.resolve``). With a noisy
    wrist sensor a second ``WristSensing`` (``sensing_true``), on the error-free readings,
    gives the squeeze the welds really carry (``F_eI_true``). ``controller_path``: one of
    ``CONTROLLER_PATHS`` (``auto``: fused wherever it applies).
    """
    scenario = resolve(scenario)
    law = scenario.law
    kernels.warm_up()  # compile or load the per-tick kernels before any tick runs
    period = scenario.control_period
    noisy = scenario.station.with_object and noise_active(scenario)
    dist = scenario.disturbance
    station = scenario_station(scenario)
    model = DualArmModel(scenario.station, scenario.model_error)
    has_impedance = law.tracks and scenario.trajectory.kind != "joint_sine"
    known_F_d = dist.enabled and dist.known_to_impedance and has_impedance
    controller = make_controller(
        station, model, scenario.controller, period, trajectory=scenario.trajectory,
        impedance=scenario.impedance,
        model_backend=scenario.model_backend, F_d_input=known_F_d, path=controller_path,
        reaction_forces=station.object_body is not None and not noisy)
    fused = controller.tick_system is not None
    builder = DiagramBuilder()
    st = builder.AddSystem(station.diagram)
    ctrl = builder.AddSystem(controller.diagram)
    builder.Connect(st.GetOutputPort("state"), ctrl.GetInputPort("state"))
    if station.object_body is not None:
        builder.Connect(st.GetOutputPort("wrist_wrench"), ctrl.GetInputPort("wrist_wrench"))
    builder.Connect(ctrl.GetOutputPort("torque"), st.GetInputPort("actuation"))
    if known_F_d:
        builder.Connect(st.GetOutputPort("F_d"), ctrl.GetInputPort("F_d"))
    if controller.diagram.HasInputPort("reaction_forces"):
        builder.Connect(st.GetOutputPort("reaction_forces"),
                        ctrl.GetInputPort("reaction_forces"))

    # Logged streams, in the order read_logs lists their arrays: (stream, port, split).
    streams: list[tuple[str, object, dict[str, np.ndarray] | None]] = []
    streams.append(("plant_state", st.GetOutputPort("state"), state_split(station)))
    if station.object_body is not None:
        if noisy:
            # The squeeze the welds really carry (what the controller would read from a
            # perfect sensor), logged as F_eI_true so the metrics judge the force, not noise.
            truth = builder.AddNamedSystem("sensing_true", wrist_sensing(station))
            builder.Connect(st.GetOutputPort("wrist_wrench_true"), truth.wrist_wrench)
            builder.Connect(ctrl.GetOutputPort("model"), truth.model)
            streams.append(("sensing_true", truth.F_eI, {"F_eI_true": np.arange(N_WRENCH)}))
        if not fused:
            streams.append(("sensing", ctrl.GetOutputPort("bundle"), SENSING_SPLIT))
    if fused:
        # The fused controller's [torque, held, bundle] in one piece: one logger, not three.
        slices = tick_slices(model.n_arm)
        held, bundle = slices["held"].start, slices["bundle"].start
        split = {"tau": np.arange(2 * model.n_arm),
                 **{k: held + v for k, v in held_split(model.n_arm).items()},
                 **{k: bundle + v for k, v in SENSING_SPLIT.items()}}
        streams.append(("controller", ctrl.GetOutputPort("logged"), split))
    tick_logged = {}
    if fused and ticks_at_plant_step(scenario):
        # The tick logs the plant state and its own fields itself (fused.TickLog): the same
        # samples as the two loggers, without their publish event every tick.
        tick_log = controller.tick_system.enable_log(
            int(np.ceil(scenario.duration / period - 1e-9)) + 2, period)
        tick_logged = {s[0]: s for s in streams if s[0] in ("plant_state", "controller")}
    if station.pads is not None:
        streams.append(("pad_contact", st.GetOutputPort("pad_contact"),
                        PAD_CONTACT_SPLIT))
    if controller.diagram.HasOutputPort("held") and not fused:
        # s, tau_law and the references the law used (so no second evaluation of them), from
        # one state port that Drake serves without Python.
        streams.append(("held", ctrl.GetOutputPort("held"), held_split(model.n_arm)))
    if scenario.control_delay_ticks > 0:
        # tau is logged as the law computed it, tau_applied as the plant applies it.
        streams.append(("tau_applied", st.GetOutputPort("net_actuation"), None))
    if not fused:
        streams.append(("tau", ctrl.GetOutputPort("torque"), None))
    if dist.enabled:
        streams.append(("f_d", st.GetOutputPort("f_d"), None))

    sinks = [s for s in streams if s[0] not in tick_logged]
    logger_diagram, loggers, columns = add_loggers(builder, sinks, period) if sinks \
        else (None, {}, {})
    if tick_logged:
        # In the streams' order (plant_state first: read_arrays takes the sample times from
        # the first stream), the arrays in log.npz's order.
        loggers = {**tick_log.streams(), **loggers}
        columns = {array: (stream, np.asarray(cols)) if stream in tick_logged
                   else columns[array] for stream, _, split in streams
                   for array, cols in (split or {stream: None}).items()}
    builder.ExportOutput(st.GetOutputPort("state"), "plant.state")
    diagram = builder.Build()
    diagram.set_name("dualarm_" + law.name)
    constants = {}
    if controller.F_eId is not None:
        constants["F_eId"] = controller.F_eId
    return DualArmDiagram(diagram=diagram, station=station, model=model, loggers=loggers,
                          columns=columns, object_motion=controller.object_motion,
                          scenario=scenario, constants=constants, controller=controller,
                          logger_diagram=logger_diagram)
