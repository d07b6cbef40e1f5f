"""The paper's physical models as pure batched functions (numpy or torch, leading batch dimension)."""

from seasar.sitl.models.charging import (
    charging_urgency,
    harvested_energy_wh,
    received_power_w,
    residual_energy_wh,
)
from seasar.sitl.models.energy import (
    uav_endurance_s,
    uav_energy_step_wh,
    uav_flight_power_w,
    uav_power_w,
    usv_energy_step_wh,
    usv_fleet_energy_wh,
    usv_travel_distance_m,
)
from seasar.sitl.models.kinematics import (
    attitude_from_motion,
    deck_landing_step,
    limit_speed,
    step_point_mass,
    step_vertical,
    track_velocity,
)
from seasar.sitl.models.params import (
    CameraParams,
    ChargerParams,
    GridParams,
    UAVParams,
    USVParams,
    USVSensorParams,
)
from seasar.sitl.models.sensors import (
    cell_of,
    footprint_cells,
    footprint_half_cells,
    observe,
    targets_in_cells,
)

__all__ = [
    "CameraParams",
    "ChargerParams",
    "GridParams",
    "UAVParams",
    "USVParams",
    "USVSensorParams",
    "attitude_from_motion",
    "cell_of",
    "charging_urgency",
    "deck_landing_step",
    "footprint_cells",
    "footprint_half_cells",
    "harvested_energy_wh",
    "limit_speed",
    "observe",
    "received_power_w",
    "residual_energy_wh",
    "step_point_mass",
    "step_vertical",
    "targets_in_cells",
    "track_velocity",
    "uav_endurance_s",
    "uav_energy_step_wh",
    "uav_flight_power_w",
    "uav_power_w",
    "usv_energy_step_wh",
    "usv_fleet_energy_wh",
    "usv_travel_distance_m",
]
