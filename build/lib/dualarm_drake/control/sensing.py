"""Wrist force/torque sensing: reaction wrenches -> F_A, F_B, F_e, F_eI (eq. 13-16)."""

from __future__ import annotations

import numpy as np
from pydrake.common.value import Value
from pydrake.multibody.math import SpatialForce
from pydrake.systems.framework import BasicVector, Context

from dualarm_drake.base.systems import TickSystem
from dualarm_drake.control import kernels as K
from dualarm_drake.control.model import model_value
from dualarm_drake.robot.iiwa import ARMS
from dualarm_drake.station.station import Station


class WristSensing(TickSystem):
    """Inputs ``reaction_forces`` (plant) and ``model``; outputs F_A, F_B (6 each: the
    wrench each end-effector applies on the object, referred to its COM, world frame,
    eq. 13-14), F_e (12), F_eI (12, eq. 16), p_obj_est (3), and ``bundle`` (27: all of them,
    [F_A, F_B, F_eI, p_obj_est], so a single logger records them).

    The object's COM is estimated from the tool poses and the grasp offsets at q_start
    (the rigid grasp of eq. 17), not read from the simulator. ``bundle`` is computed once per
    tick by ``kernels.sensing_eval``; the other outputs are slices of it.
    """

    def __init__(self, station: Station, tool_mass: float | None = None,
                 noise_input: bool = False) -> None:
        super().__init__()
        self._joints = [station.sensor_joint_index[a] for a in ARMS]
        # The tool body's mass from the model (the sensor reads its weight too).
        tool_mass = station.tools["iiwa_a"].default_mass() if tool_mass is None else tool_mass
        plant = station.plant
        ctx = plant.CreateDefaultContext()
        X_WO = station.X_WO_start
        p_TO = np.array([
            (plant.EvalBodyPoseInWorld(ctx, station.tools[a]).inverse() @ X_WO).translation()
            for a in ARMS
        ])
        self._params = np.concatenate(
            [p_TO.ravel(), [tool_mass], np.asarray(station.config.gravity, float)])
        self._reaction = np.zeros(12)
        self.reaction_forces = self.DeclareAbstractInputPort(
            "reaction_forces", Value([SpatialForce()] * plant.num_joints())
        )
        self.model = self.DeclareAbstractInputPort("model", model_value())
        tickets = {self.input_port_ticket(self.reaction_forces.get_index()),
                   self.input_port_ticket(self.model.get_index())}
        # Optional sensor error (uncertainty.py): 12 = per arm [f; n] in the sensor (tool)
        # frame, added to the reading before anything is computed from it. Declared only
        # when asked for, so the noiseless diagram is exactly the one without the feature.
        self.wrench_noise = None
        if noise_input:
            self.wrench_noise = self.DeclareVectorInputPort("wrench_noise", 12)
            tickets.add(self.input_port_ticket(self.wrench_noise.get_index()))
        # Bound once: these run every control tick.
        self._forces_of, self._model_of = self.reaction_forces.Eval, self.model.Eval
        self._eval = K.sensing_eval
        self.bundle = self.DeclareVectorOutputPort(
            "bundle", K.SENSING_SIZE, self._calc, tickets)
        for name, lo, hi in (
            ("F_A", 0, 6), ("F_B", 6, 12), ("F_e", 0, 12), ("F_eI", 12, 24), ("p_obj_est", 24, 27)
        ):
            port = self.DeclareVectorOutputPort(
                name, hi - lo, self._slicer(lo, hi), {self.bundle.cache_entry().ticket()}
            )
            setattr(self, name, port)

    def _slicer(self, lo: int, hi: int):
        def calc(context: Context, out: BasicVector) -> None:
            out.SetFromVector(self.bundle.Eval(context)[lo:hi])

        return calc

    def _calc(self, context: Context, out: BasicVector) -> None:
        forces = self._forces_of(context)
        ja, jb = self._joints
        r = self._reaction  # [n; f] on each tool, tool frame: add sensor-frame terms here
        r[0:6] = forces[ja].get_coeffs()
        r[6:12] = forces[jb].get_coeffs()
        if self.wrench_noise is not None:  # the port is [f; n] per arm, Drake's [n; f]
            r += self.wrench_noise.Eval(context).reshape(2, 2, 3)[:, ::-1].ravel()
        self._eval(r, self._model_of(context), self._params, out.get_mutable_value())
