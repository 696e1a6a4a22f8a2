"""energy layer: vehicle power models (eq. 5-9) and their online calibration (RLS, eq. 8)."""

from gdgaco_mav.energy.models import (
    G_M_S2,
    ground_edge_energy_j,
    ground_power_linear_w,
    ground_power_w,
    ground_traction_force_n,
    multirotor_edge_energy_j,
    multirotor_edge_time_s,
    multirotor_power_w,
)
from gdgaco_mav.energy.rls import GroundEnergyRLS, RecursiveLeastSquares, eq8_response_predictor

__all__ = [
    "GroundEnergyRLS",
    "RecursiveLeastSquares",
    "eq8_response_predictor",
    "G_M_S2",
    "ground_edge_energy_j",
    "ground_power_linear_w",
    "ground_power_w",
    "ground_traction_force_n",
    "multirotor_edge_energy_j",
    "multirotor_edge_time_s",
    "multirotor_power_w",
]
