"""Evaluates the controller's model once per plant state and shares it (ModelEval)."""

from __future__ import annotations

import numpy as np
from pydrake.common.value import Value
from pydrake.systems.framework import BasicVector, Context, LeafSystem

from dualarm_drake.dynamics import DualArmModel, ModelEval
from dualarm_drake.station import Station


class ModelEvaluator(LeafSystem):
    """plant_state -> model (ModelEval: M, C qdot, G, tool poses, J, Jdot qdot), q, v.

    Output ports are cached, so every consumer in a tick reads one evaluation. ``split``
    also fills ModelEval.Cv and .G separately (one more Drake call; the hold needs G).
    """

    def __init__(self, station: Station, model: DualArmModel, split: bool = False) -> None:
        super().__init__()
        self._model = model
        self._split = split
        plant = station.plant
        nq = plant.num_positions()
        self._qi = np.asarray(station.q_index)
        self._vi = nq + np.asarray(station.v_index)
        self.plant_state = self.DeclareVectorInputPort(
            "plant_state", plant.num_positions() + plant.num_velocities()
        )
        ev0 = model.evaluate(
            np.concatenate([station.config.q_start_a, station.config.q_start_b]), np.zeros(14)
        )
        self.model_port = self.DeclareAbstractOutputPort(
            "model", lambda: Value(ev0), self._calc_model,
            prerequisites_of_calc={self.input_port_ticket(self.plant_state.get_index())},
        )
        self.q_port = self.DeclareVectorOutputPort("q", 14, self._calc_q)
        self.v_port = self.DeclareVectorOutputPort("v", 14, self._calc_v)

    def _calc_model(self, context: Context, out: Value) -> None:
        x = self.plant_state.Eval(context)
        out.set_value(self._model.evaluate(x[self._qi], x[self._vi], self._split))

    def _calc_q(self, context: Context, out: BasicVector) -> None:
        out.SetFromVector(self.plant_state.Eval(context)[self._qi])

    def _calc_v(self, context: Context, out: BasicVector) -> None:
        out.SetFromVector(self.plant_state.Eval(context)[self._vi])


class GravityCompensation(LeafSystem):
    """model -> torque = G(q): the hold used before any controller (arms + half payload)."""

    def __init__(self) -> None:
        super().__init__()
        self.model = self.DeclareAbstractInputPort("model", Value(ModelEval.__new__(ModelEval)))
        self.torque = self.DeclareVectorOutputPort("torque", 14, self._calc)

    def _calc(self, context: Context, out: BasicVector) -> None:
        out.SetFromVector(self.model.Eval(context).G)
