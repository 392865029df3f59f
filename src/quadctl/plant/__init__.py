"""The paper's plant: eqs. (5)-(10), ground effect (3), mixer (4), design model (14)-(19)."""

from quadctl.plant.mixer import allocation_matrix, forces_to_inputs, inputs_to_forces
from quadctl.plant.model import (
    INPUT_NAMES,
    N_INPUT,
    N_STATE,
    STATE_NAMES,
    derivative,
    f,
    ground_effect,
    small_angle_accelerations,
    vector_field,
)
from quadctl.plant.params import ModelParams, PlantParams

__all__ = [
    "INPUT_NAMES", "N_INPUT", "N_STATE", "STATE_NAMES", "ModelParams", "PlantParams",
    "allocation_matrix", "derivative", "f", "forces_to_inputs", "ground_effect", "inputs_to_forces",
    "small_angle_accelerations", "vector_field",
]
