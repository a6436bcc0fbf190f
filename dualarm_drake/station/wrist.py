"""The wrist force/torque sensors' readings as one vector (the station's ``wrist_wrench``)."""

from __future__ import annotations

import numpy as np
from pydrake.common.value import Value
from pydrake.multibody.math import SpatialForce
from pydrake.systems.framework import BasicVector, Context

from dualarm_drake.base.systems import TickSystem
from dualarm_drake.robot.layouts import N_TWIST, N_WRENCH

WRENCH_SIZE = N_WRENCH
"""Per arm (A, then B) the sensor joint's reaction [n; f] on the tool, in the tool frame."""


def reaction_forces_value(num_joints: int) -> Value:
    """The model value of the plant's reaction-force port (one ``SpatialForce`` a joint)."""
    return Value([SpatialForce()] * num_joints)


def pick_wrenches(forces: list, ja: int, jb: int, out: np.ndarray) -> None:
    """The sensor joints ``ja``, ``jb``'s reactions from the plant's reaction forces (one
    ``SpatialForce`` a joint) into ``out`` (``WRENCH_SIZE``, [n; f] per arm)."""
    out[0:N_TWIST] = forces[ja].get_coeffs()
    out[N_TWIST:WRENCH_SIZE] = forces[jb].get_coeffs()


class WristWrenches(TickSystem):
    """The two sensor joints' reaction forces, picked from the plant's reaction-force port,
    plus the sensor error when the station has one.

    ``wrist_wrench`` (WRENCH_SIZE) is per arm, A then B, the reaction [n; f] on the tool in the tool
    frame, as Drake's reaction-force port gives it, with ``wrench_noise`` added; that input
    (declared only with ``noise_input``) is per arm [f; n], the order of
    ``SensorNoiseConfig``. ``wrist_wrench_true`` (declared only with ``noise_input``) is the
    reading without the error.

    .. pydrake_system::

        name: WristWrenches
        input_ports:
        - reaction_forces
        - wrench_noise (optional)
        output_ports:
        - wrist_wrench
        - wrist_wrench_true (optional)
    """

    def __init__(self, joints: tuple[int, int], num_joints: int,
                 noise_input: bool = False) -> None:
        super().__init__()
        self._ja, self._jb = (int(j) for j in joints)
        self.reaction_forces = self.DeclareAbstractInputPort(
            "reaction_forces", reaction_forces_value(num_joints))
        # Bound once: runs every control tick. The abstract value's get_value converts the
        # joints' forces to Python with one copy fewer than the port's Eval (measured).
        self._forces_of = self.reaction_forces.EvalAbstract
        reaction = {self.input_port_ticket(self.reaction_forces.get_index())}
        self.wrench_noise = None
        self.wrist_wrench_true = None
        if noise_input:
            self.wrench_noise = self.DeclareVectorInputPort("wrench_noise", WRENCH_SIZE)
            self._noise_of = self.wrench_noise.Eval
            self.wrist_wrench = self.DeclareVectorOutputPort(
                "wrist_wrench", WRENCH_SIZE, self._calc_noisy,
                reaction | {self.input_port_ticket(self.wrench_noise.get_index())})
            self.wrist_wrench_true = self.DeclareVectorOutputPort(
                "wrist_wrench_true", WRENCH_SIZE, self._calc, reaction)
        else:
            self.wrist_wrench = self.DeclareVectorOutputPort(
                "wrist_wrench", WRENCH_SIZE, self._calc, reaction)

    # Two calcs, not one with a flag: the noiseless one runs every control tick.
    def _calc(self, context: Context, out: BasicVector) -> None:
        pick_wrenches(self._forces_of(context).get_value(), self._ja, self._jb,
                      out.get_mutable_value())

    def _calc_noisy(self, context: Context, out: BasicVector) -> None:
        self._calc(context, out)
        r = out.get_mutable_value()
        r += self._noise_of(context).reshape(2, 2, 3)[:, ::-1].ravel()  # [f; n] -> [n; f]
