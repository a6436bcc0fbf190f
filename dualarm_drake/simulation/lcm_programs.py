"""The two LCM programs: the simulated station (``dualarm station``) and the controller
(``dualarm control``), which meet only over LCM (docs/lcm.md).

Both are built from one scenario. The station is ``make_station``'s plant with each arm
behind a simulated cabinet (``station.cabinet``); it publishes ``lcmt_iiwa_status`` (both
arms' joints), each wrist's ``lcmt_force_torque``, the cube's pose (``lcmt_scope``) and
``lcmt_iiwa_status_telemetry`` every control period, and takes ``lcmt_iiwa_command``
torques. The controller is ``make_controller``'s Diagram, unchanged, fed by
``IiwaStatusReceiver`` and the decoders of ``station.messages``; it subtracts each cabinet's
gravity compensation (Drake's ``InverseDynamics`` on the same arm model) and sends the
rest with ``IiwaCommandSender``.

The loops, not an ``LcmInterfaceSystem``, hand the messages to the subscribers
(``ExecuteForcedEvents``), so that a step's inputs are exactly the messages of that step:

- status k carries the state x_k after k control periods (the wrist reaction of the step
  that produced it); the station steps from x_k with the command that answers status k;
- the controller answers status 0 with its initial torque and status k >= 1 with the tick
  that sees x_k. That is the in-process timing (``simulation.diagram``: Drake publishes at t
  before it updates at t, and the plant's step comes before the controller's tick), so a
  lock-step run over LCM logs what ``dualarm run`` logs (``tests/test_lcm.py``).
"""

from __future__ import annotations

import dataclasses as dc
from collections.abc import Callable

import numpy as np
from drake import lcmt_iiwa_command, lcmt_iiwa_status
from pydrake.lcm import DrakeLcm, DrakeLcmParams
from pydrake.manipulation import (
    IiwaCommandSender,
    IiwaControlMode,
    IiwaDriver,
    IiwaStatusReceiver,
    IiwaStatusSender,
    SimIiwaDriver,
)
from pydrake.systems.controllers import InverseDynamics
from pydrake.systems.framework import Diagram, DiagramBuilder, TriggerType
from pydrake.systems.lcm import LcmPublisherSystem, LcmSubscriberSystem
from pydrake.systems.primitives import (
    ConstantVectorSource,
    Demultiplexer,
    MatrixGain,
    Multiplexer,
    PassThrough,
)

from dualarm_drake.control import kernels
from dualarm_drake.control.controller import make_controller
from dualarm_drake.laws.registry import LAWS
from dualarm_drake.model.dynamics import DualArmModel
from dualarm_drake.robot.arms import arm_description
from dualarm_drake.robot.iiwa import ARMS
from dualarm_drake.scenario.lcm_urls import probe_lcm_url
from dualarm_drake.scenario.schema import LcmConfig, Scenario, ScenarioError
from dualarm_drake.scenario.stochastic import resolve
from dualarm_drake.simulation.diagram import (
    SENSING_SPLIT,
    add_loggers,
    held_split,
    read_arrays,
    scenario_station,
    state_split,
)
from dualarm_drake.station.cabinet import (
    CABINET_JOINTS,
    PAIR_JOINTS,
    CabinetHold,
    cabinet_plant,
    hold_gains,
)
from dualarm_drake.station.station import Station
from dualarm_drake.station.wrist import WRENCH_SIZE

POSE_SIZE = 7
"""The cube's pose: quaternion (w, x, y, z), then position (the station's ``object_pose``)."""

STATUS_FIELDS = ("position_commanded", "position_measured", "velocity_estimated",
                 "torque_commanded", "torque_measured", "torque_external")
"""The ``IiwaStatusSender`` inputs, each fed by both arms' ``SimIiwaDriver`` outputs."""


@dc.dataclass(frozen=True)
class Channels:
    """The channel names of ``LcmConfig``, each with the bus's ``channel_suffix``."""

    status: str
    command: str
    telemetry: str
    wrench: tuple[str, str]
    object_pose: str

    @classmethod
    def of(cls, config: LcmConfig) -> Channels:
        """The channels ``config`` names, on its bus."""
        suffix = bus_params(config).channel_suffix
        return cls(config.status_channel + suffix, config.command_channel + suffix,
                   config.telemetry_channel + suffix,
                   tuple(c + suffix for c in config.wrench_channels),
                   config.object_pose_channel + suffix)


def bus_params(config: LcmConfig) -> DrakeLcmParams:
    """The ``DrakeLcmParams`` of the bus ``config.lcm_bus`` names."""
    if config.lcm_bus not in config.lcm_buses:
        raise ScenarioError(f"lcm.lcm_bus: '{config.lcm_bus}' is not a key of lcm.lcm_buses "
                            f"({sorted(config.lcm_buses)})")
    return config.lcm_buses[config.lcm_bus]


def make_lcm(scenario: Scenario) -> DrakeLcm:
    """The scenario's LCM bus (Drake's ``DrakeLcm`` of its ``DrakeLcmParams``); a URL LCM
    cannot open is a ``ScenarioError`` naming it, and so is an unreachable ``tcpq://``
    server (``probe_lcm_url``), before the programs wait for a peer."""
    params = bus_params(scenario.lcm)
    probe_lcm_url(params.lcm_url, f"lcm.lcm_buses.{scenario.lcm.lcm_bus}.lcm_url")
    try:
        return DrakeLcm(params)
    except RuntimeError as err:
        raise ScenarioError(f"lcm.lcm_buses.{scenario.lcm.lcm_bus}.lcm_url: cannot open "
                            f"'{params.lcm_url}': {' '.join(str(err).split())}") from err


def check_lcm_scenario(scenario: Scenario) -> None:
    """What the LCM programs cannot run, as one ``ScenarioError`` naming the field."""
    cfg = scenario.lcm
    bus_params(cfg)
    if len(cfg.wrench_channels) != len(ARMS):
        raise ScenarioError(f"lcm.wrench_channels: one channel per arm ({len(ARMS)}), got "
                            f"{len(cfg.wrench_channels)}")
    for name in ("command_expire_s", "station_timeout_s", "startup_timeout_s",
                 "lock_step_timeout_s", "realtime_rate"):
        if not getattr(cfg, name) > 0:
            raise ScenarioError(f"lcm.{name}: must be > 0, got {getattr(cfg, name)}")
    if not scenario.station.with_object:
        raise ScenarioError("station.with_object: the LCM programs need the cube")
    arm = arm_description(scenario.station)
    if arm.n_joints != CABINET_JOINTS:
        raise ScenarioError(f"station.arm: the LCM programs run Drake's iiwa driver "
                            f"({CABINET_JOINTS} joints per arm); '{arm.name}' has "
                            f"{arm.n_joints}")
    if scenario.disturbance.enabled and scenario.disturbance.known_to_impedance:
        raise ScenarioError("disturbance.known_to_impedance: the station does not send f_d "
                            "over LCM")
    if not scenario.law.tracks:
        raise ScenarioError("controller: the LCM controller runs the tracking laws ("
                            + ", ".join(n for n, law in LAWS.items() if law.tracks) + ")")
    ratio = scenario.control_period / scenario.station.plant_config.time_step
    micros = scenario.control_period * 1e6
    if abs(ratio - round(ratio)) > 1e-9 or abs(micros - round(micros)) > 1e-6:
        raise ScenarioError("control_period: must be a whole number of plant steps and of "
                            "microseconds (LCM times are microseconds)")


def _arm_selector(station: Station, arms: tuple[str, ...]) -> np.ndarray:
    """Rows picking [q; v] of ``arms`` (in order) from the plant state."""
    plant = station.plant
    nq, nx = plant.num_positions(), plant.num_multibody_states()
    rows = []
    for arm in arms:
        k = ARMS.index(arm)
        rows.append(station.q_index[CABINET_JOINTS * k:CABINET_JOINTS * (k + 1)])
    q_rows = np.concatenate(rows)
    v_rows = np.concatenate([nq + station.v_index[CABINET_JOINTS * ARMS.index(a):
                                                  CABINET_JOINTS * (ARMS.index(a) + 1)]
                             for a in arms])
    S = np.zeros((2 * len(q_rows), nx))
    S[np.arange(len(q_rows)), q_rows] = 1.0
    S[len(q_rows) + np.arange(len(v_rows)), v_rows] = 1.0
    return S


@dc.dataclass
class Program:
    """A built LCM program: its Diagram, its publishers, its loggers."""

    diagram: Diagram
    station: Station
    scenario: Scenario
    publishers: dict[str, LcmPublisherSystem]
    subscribers: dict[str, LcmSubscriberSystem]
    loggers: dict
    columns: dict[str, tuple[str, np.ndarray]]
    constants: dict[str, np.ndarray] = dc.field(default_factory=dict)
    object_motion: Callable | None = None
    cabinet_plants: list = dc.field(default_factory=list)
    """The cabinets' arm models (the drivers and gravity systems hold references to them)."""
    status_bus: DrakeLcm | None = None
    """The controller's private bus of its status subscriber: the loop forwards only the
    statuses it has checked."""
    controller_path: str = ""
    """The controller's tick (``fused`` or ``blocks``); empty for the station."""

    def read_logs(self, context) -> dict[str, np.ndarray]:
        """Every logged array (N x k, ``t`` N), as ``DualArmDiagram.read_logs``."""
        arrays = read_arrays(self.loggers, self.columns, self.constants, context)
        n = min(len(a) for a in arrays.values())
        return {k: v[:n] for k, v in arrays.items()}


def make_station_program(scenario: Scenario, lcm: DrakeLcm) -> Program:
    """The simulated station with its two cabinets and LCM publishers.

    .. pydrake_system::

        name: dualarm_station
        input_ports:
        - command
        - hold
        output_ports:
        - state
        - wrist_wrench
        - object_pose

    ``command`` (PAIR_JOINTS) is the torque the latest valid command asks for (the loop
    decodes the ``lcmt_iiwa_command``), ``hold`` ``CabinetHold``'s [flag; q_hold]; ``state``,
    ``wrist_wrench`` and ``object_pose`` are the station's (the loop publishes the last two,
    ``station.messages``). ``lcmt_iiwa_status`` goes out through Drake's
    ``IiwaStatusSender`` and ``LcmPublisherSystem``.
    """
    scenario = resolve(scenario)
    check_lcm_scenario(scenario)
    channels = Channels.of(scenario.lcm)
    period = scenario.control_period
    station = scenario_station(scenario)
    builder = DiagramBuilder()
    st = builder.AddSystem(station.diagram)
    # Each driver keeps a reference to its controller plant: keep them alive with the program.
    plants = [cabinet_plant(scenario.station, arm, scenario.station.gravity) for arm in ARMS]
    M_diag = []
    for arm, plant in zip(ARMS, plants, strict=True):
        ctx = plant.CreateDefaultContext()
        plant.SetPositions(ctx, np.asarray(getattr(scenario.station, f"q_start_{arm[-1]}")))
        M_diag.append(np.diag(plant.CalcMassMatrix(ctx)))
    kp, kd = hold_gains(np.concatenate(M_diag), scenario.station.plant_config.time_step)
    hold = builder.AddNamedSystem("cabinet_hold", CabinetHold(kp, kd))
    both = builder.AddNamedSystem("arm_state", MatrixGain(_arm_selector(station, ARMS)))
    builder.Connect(st.GetOutputPort("state"), both.get_input_port())
    builder.Connect(both.get_output_port(), hold.state)
    builder.ExportInput(hold.command, "command")
    builder.ExportInput(hold.hold, "hold")
    per_arm = [CABINET_JOINTS] * len(ARMS)
    split = builder.AddNamedSystem("torque_split", Demultiplexer(per_arm))
    builder.Connect(hold.torque, split.get_input_port())
    no_contact = builder.AddNamedSystem("no_external_torque",
                                        ConstantVectorSource(np.zeros(CABINET_JOINTS)))
    actuation = builder.AddNamedSystem("actuation", Multiplexer(per_arm))
    muxes = {name: builder.AddNamedSystem(f"status_{name}", Multiplexer(per_arm))
             for name in STATUS_FIELDS}
    config = IiwaDriver(control_mode="torque_only", lcm_status_period=period)
    for k, arm in enumerate(ARMS):
        driver = builder.AddNamedSystem(f"{arm}_cabinet", SimIiwaDriver(config, plants[k]))
        sel = builder.AddNamedSystem(f"{arm}_state", MatrixGain(_arm_selector(station, (arm,))))
        builder.Connect(st.GetOutputPort("state"), sel.get_input_port())
        builder.Connect(sel.get_output_port(), driver.GetInputPort("state"))
        builder.Connect(no_contact.get_output_port(),
                        driver.GetInputPort("generalized_contact_forces"))
        builder.Connect(split.get_output_port(k), driver.GetInputPort("torque"))
        builder.Connect(driver.GetOutputPort("actuation"), actuation.get_input_port(k))
        for name, mux in muxes.items():
            builder.Connect(driver.GetOutputPort(name), mux.get_input_port(k))
    builder.Connect(actuation.get_output_port(), st.GetInputPort("actuation"))
    sender = builder.AddNamedSystem("iiwa_status_sender", IiwaStatusSender(PAIR_JOINTS))
    for name, mux in muxes.items():
        builder.Connect(mux.get_output_port(), sender.GetInputPort(name))
    forced = {TriggerType.kForced}
    pubs = {"status": builder.AddNamedSystem("iiwa_status_publisher", LcmPublisherSystem.Make(
        channels.status, lcmt_iiwa_status, lcm, use_cpp_serializer=True,
        publish_triggers=forced))}
    builder.Connect(sender.get_output_port(), pubs["status"].get_input_port())
    builder.ExportOutput(st.GetOutputPort("wrist_wrench"), "wrist_wrench")
    builder.ExportOutput(st.GetOutputPort("object_pose"), "object_pose")
    streams = [("plant_state", st.GetOutputPort("state"), state_split(station)),
               ("tau_applied", st.GetOutputPort("net_actuation"), None),
               ("tau_cabinet", hold.torque, None),
               ("wrist_wrench", st.GetOutputPort("wrist_wrench"), None)]
    if scenario.disturbance.enabled:
        streams.append(("f_d", st.GetOutputPort("f_d"), None))
    _, loggers, columns = add_loggers(builder, streams, period)
    builder.ExportOutput(st.GetOutputPort("state"), "state")
    diagram = builder.Build()
    diagram.set_name("dualarm_station")
    return Program(diagram=diagram, station=station, scenario=scenario, publishers=pubs,
                   subscribers={}, loggers=loggers, columns=columns, cabinet_plants=plants)


def make_controller_program(scenario: Scenario, lcm: DrakeLcm,
                            controller_path: str = "auto") -> Program:
    """The controller program: subscribers and receivers -> ``make_controller`` -> minus the
    cabinets' gravity compensation -> ``IiwaCommandSender`` -> publisher, with the loggers
    of ``dualarm run``. ``controller_path``: ``make_controller``'s (``auto``: the fused tick
    wherever it applies, as ``dualarm run``).

    .. pydrake_system::

        name: dualarm_control
        input_ports:
        - wrist_wrench
        - object_pose
        output_ports:
        - torque

    ``wrist_wrench`` (WRENCH_SIZE) and ``object_pose`` (POSE_SIZE) are fixed by the loop from
    their messages (``station.messages``); ``lcmt_iiwa_status`` comes in through Drake's
    ``LcmSubscriberSystem`` and ``IiwaStatusReceiver``.
    """
    scenario = resolve(scenario)
    check_lcm_scenario(scenario)
    kernels.warm_up()
    channels = Channels.of(scenario.lcm)
    period = scenario.control_period
    # The station plant is built for its handles (state layout, grasp, tool poses): the
    # controller never steps it.
    station = scenario_station(scenario)
    plant = station.plant
    model = DualArmModel(scenario.station, scenario.model_error)
    controller = make_controller(
        station, model, scenario.controller, period, trajectory=scenario.trajectory,
        impedance=scenario.impedance,
        model_backend=scenario.model_backend, F_d_input=False, path=controller_path)
    builder = DiagramBuilder()
    status_bus = DrakeLcm("memq://")
    subs = {"status": builder.AddNamedSystem("iiwa_status_subscriber", LcmSubscriberSystem.Make(
        channels.status, lcmt_iiwa_status, status_bus, use_cpp_serializer=True))}
    receiver = builder.AddNamedSystem("iiwa_status_receiver", IiwaStatusReceiver(PAIR_JOINTS))
    builder.Connect(subs["status"].get_output_port(), receiver.get_input_port())
    # The wrist readings and the cube pose: inputs the loop fixes from their messages.
    wrench = builder.AddNamedSystem("wrist_wrench", PassThrough(WRENCH_SIZE))
    builder.ExportInput(wrench.get_input_port(), "wrist_wrench")
    pose = builder.AddNamedSystem("object_pose", PassThrough(POSE_SIZE))
    builder.ExportInput(pose.get_input_port(), "object_pose")
    # The plant state the controller reads, assembled from the messages: [q; v] of the arms
    # where the plant has them, the cube's pose from its message (its velocity is unknown:
    # zero; the controller reads only the arms').
    nq, nx = plant.num_positions(), plant.num_multibody_states()
    start = station.object_body.floating_positions_start()
    n, n_arm = PAIR_JOINTS, CABINET_JOINTS
    gather = builder.AddNamedSystem("measured", Multiplexer([n, n, POSE_SIZE]))
    builder.Connect(receiver.get_position_measured_output_port(), gather.get_input_port(0))
    builder.Connect(receiver.get_velocity_estimated_output_port(), gather.get_input_port(1))
    builder.Connect(pose.get_output_port(), gather.get_input_port(2))
    n_in = 2 * n + POSE_SIZE
    S = np.zeros((nx, n_in))
    S[station.q_index, np.arange(n)] = 1.0
    S[nq + station.v_index, n + np.arange(n)] = 1.0
    S[start + np.arange(POSE_SIZE), 2 * n + np.arange(POSE_SIZE)] = 1.0
    state = builder.AddNamedSystem("measured_state", MatrixGain(S))
    builder.Connect(gather.get_output_port(), state.get_input_port())
    ctrl = builder.AddSystem(controller.diagram)
    builder.Connect(state.get_output_port(), ctrl.GetInputPort("state"))
    builder.Connect(wrench.get_output_port(), ctrl.GetInputPort("wrist_wrench"))
    # tau_command = tau - [g_A; g_B]: what a torque-only cabinet must be sent.
    plants, gravity = [], []
    for k, arm in enumerate(ARMS):
        plants.append(cabinet_plant(scenario.station, arm, scenario.station.gravity))
        g = builder.AddNamedSystem(f"{arm}_cabinet_gravity", InverseDynamics(
            plants[-1], InverseDynamics.InverseDynamicsMode.kGravityCompensation))
        sel = np.zeros((2 * n_arm, n_in))  # this arm's [q; v] from [q (n); v (n); pose]
        sel[np.arange(n_arm), n_arm * k + np.arange(n_arm)] = 1.0
        sel[n_arm + np.arange(n_arm), n + n_arm * k + np.arange(n_arm)] = 1.0
        pick = builder.AddNamedSystem(f"{arm}_measured_state", MatrixGain(sel))
        builder.Connect(gather.get_output_port(), pick.get_input_port())
        builder.Connect(pick.get_output_port(), g.get_input_port_estimated_state())
        gravity.append(g)
    stack = builder.AddNamedSystem("torque_and_gravity",
                                   Multiplexer([n] + [n_arm] * len(ARMS)))
    builder.Connect(ctrl.GetOutputPort("torque"), stack.get_input_port(0))
    for k, g in enumerate(gravity):
        builder.Connect(g.get_output_port_generalized_force(), stack.get_input_port(k + 1))
    minus = builder.AddNamedSystem("minus_cabinet_gravity",
                                   MatrixGain(np.hstack([np.eye(n), -np.eye(n)])))
    builder.Connect(stack.get_output_port(), minus.get_input_port())
    sender = builder.AddNamedSystem("iiwa_command_sender",
                                    IiwaCommandSender(n, IiwaControlMode.kTorqueOnly))
    builder.Connect(minus.get_output_port(), sender.get_torque_input_port())
    pubs = {"command": builder.AddNamedSystem("iiwa_command_publisher",
                                              LcmPublisherSystem.Make(
        channels.command, lcmt_iiwa_command, lcm, use_cpp_serializer=True,
        publish_triggers={TriggerType.kForced}))}
    builder.Connect(sender.get_output_port(), pubs["command"].get_input_port())
    streams = [("plant_state", state.get_output_port(), state_split(station)),
               ("sensing", ctrl.GetOutputPort("bundle"), SENSING_SPLIT),
               ("held", ctrl.GetOutputPort("held"), held_split()),
               ("tau", ctrl.GetOutputPort("torque"), None),
               ("tau_command", minus.get_output_port(), None)]
    _, loggers, columns = add_loggers(builder, streams, period)
    builder.ExportOutput(ctrl.GetOutputPort("torque"), "torque")
    diagram = builder.Build()
    diagram.set_name("dualarm_control_" + scenario.law.name)
    constants = {"F_eId": controller.F_eId} if controller.F_eId is not None else {}
    return Program(diagram=diagram, station=station, scenario=scenario, publishers=pubs,
                   subscribers=subs, loggers=loggers, columns=columns, constants=constants,
                   object_motion=controller.object_motion, cabinet_plants=plants,
                   status_bus=status_bus, controller_path=controller.path)
