"""Eq. (4) of Lee, Kim & Sastry (2009): rotor forces F1..F4 to inputs u, and its inverse."""

from __future__ import annotations

import numpy as np

from quadctl.plant.params import PlantParams


def allocation_matrix(params: PlantParams) -> np.ndarray:
    """Matrix M with u = M @ F, eq. (4)."""
    m, J1, J2, J3, rho = params.mass, params.J1, params.J2, params.J3, params.rho
    return np.array([
        [1.0 / m, 1.0 / m, 1.0 / m, 1.0 / m],
        [0.0, 1.0 / J1, 0.0, -1.0 / J1],
        [-1.0 / J2, 0.0, 1.0 / J2, 0.0],
        [rho / J3, -rho / J3, rho / J3, -rho / J3],
    ])


def forces_to_inputs(F, params: PlantParams) -> np.ndarray:
    """u = [u1, u2, u3, u4] from rotor forces F (..., 4), eq. (4)."""
    return np.asarray(F) @ allocation_matrix(params).T


def inputs_to_forces(u, params: PlantParams) -> np.ndarray:
    """Rotor forces F1..F4 [N] from inputs u (..., 4): the mixer, the inverse of eq. (4)."""
    return np.asarray(u) @ np.linalg.inv(allocation_matrix(params)).T
