"""The controller's side of the LCM messages that are not Drake iiwa messages.

``IiwaStatusReceiver`` and ``IiwaCommandSender`` (Drake) translate the iiwa messages; these
two systems decode the wrist sensors' ``lcmt_force_torque`` and the cube pose's
``lcmt_scope`` (``station.cabinet`` encodes them) back into the vectors the in-process
controller reads from the station.
"""

from __future__ import annotations

import numpy as np
from drake import lcmt_force_torque, lcmt_scope
from pydrake.common.value import Value
from pydrake.systems.framework import BasicVector, Context

from dualarm_drake.base.systems import TickSystem
from dualarm_drake.station.wrist import WRENCH_SIZE


class WristWrenchDecoder(TickSystem):
    """``wrench_a``, ``wrench_b`` (``lcmt_force_torque``) -> ``wrist_wrench`` (12: per arm
    [n; f], tool frame: the station's ``wrist_wrench``).

    .. pydrake_system::

        name: WristWrenchDecoder
        input_ports:
        - wrench_a
        - wrench_b
        output_ports:
        - wrist_wrench
    """

    def __init__(self) -> None:
        super().__init__()
        self.inputs = [self.DeclareAbstractInputPort(f"wrench_{n}",
                                                     Value[object](lcmt_force_torque()))
                       for n in "ab"]
        self.wrist_wrench = self.DeclareVectorOutputPort("wrist_wrench", WRENCH_SIZE,
                                                         self._calc)

    def _calc(self, context: Context, out: BasicVector) -> None:
        w = np.empty(WRENCH_SIZE)
        for k, port in enumerate(self.inputs):
            m = port.Eval(context)
            w[6 * k:6 * k + 6] = (m.tx, m.ty, m.tz, m.fx, m.fy, m.fz)
        out.SetFromVector(w)


class ObjectPoseDecoder(TickSystem):
    """``message`` (``lcmt_scope`` of 7) -> ``object_pose`` (7: quaternion w, x, y, z and
    position). Before the first message: the identity at the origin.

    .. pydrake_system::

        name: ObjectPoseDecoder
        input_ports:
        - message
        output_ports:
        - object_pose
    """

    def __init__(self) -> None:
        super().__init__()
        self.message = self.DeclareAbstractInputPort("message", Value[object](lcmt_scope()))
        self.object_pose = self.DeclareVectorOutputPort("object_pose", 7, self._calc)

    def _calc(self, context: Context, out: BasicVector) -> None:
        m = self.message.Eval(context)
        if m.size != 7:
            out.SetFromVector(np.r_[1.0, np.zeros(6)])
            return
        out.SetFromVector(np.asarray(m.value, float))
