"""Ego vehicle geometry: nuPlan's Chrysler Pacifica parameters (nuplan get_pacifica_parameters)."""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True, slots=True)
class VehicleParameters:
    width: float = 2.297
    front_length: float = 4.049
    rear_length: float = 1.127
    length: float = 5.176
    rear_axle_to_center: float = 1.461
    wheel_base: float = 3.089
    cog_position_from_rear_axle: float = 1.67
    height: float = 1.777


PACIFICA = VehicleParameters()
