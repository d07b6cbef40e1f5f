"""Physical constants of the vehicles, chargers and sensors.

Defaults are the paper's Table 1 where it gives a value; every other default is argued, with its source,
in ``docs/assumptions.md`` (the section named in each field's help). All units are SI unless the name says
otherwise (``_wh``, ``_deg``, ``_km_h``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from seasar.sitl.configlib import documented


@dataclass(frozen=True)
class UAVParams:
    """Rotary-wing UAV: power model Eq. (9), battery, flight envelope."""

    p0_w: float = documented(79.8563, "Blade profile power in hover P0 [W] (Zeng et al. 2019, Table I)")
    py_w: float = documented(88.6279, "Induced power in hover Py [W] (Zeng et al. 2019, Table I)")
    u_tip_m_s: float = documented(120.0, "Rotor blade tip speed U_tip [m/s] (Zeng et al. 2019)")
    v0_m_s: float = documented(4.03, "Mean rotor-induced velocity in hover v0 [m/s] (Zeng et al. 2019)")
    d0: float = documented(0.6, "Fuselage drag ratio d0 (Table 1)")
    rho_kg_m3: float = documented(1.225, "Air density rho_a [kg/m^3] (Table 1)")
    solidity: float = documented(0.05, "Rotor solidity S_R (Table 1)")
    disc_area_m2: float = documented(0.18, "Total rotor disc area A_s [m^2] (Table 1)")
    p_com_w: float = documented(5.0, "Fixed communication power P_com [W] (assumptions: communication power)")
    e_max_wh: float = documented(97.58, "Battery capacity E_max [Wh] (Table 1)")
    e_th_frac: float = documented(0.20, "Reserve threshold E_th as a fraction of E_max (Table 1)")
    cruise_speed_km_h: float = documented(40.0, "Level cruise speed v [km/h] (Table 1)")
    max_speed_m_s: float = documented(15.0, "Horizontal speed limit [m/s] (assumptions: kinematics)")
    max_accel_m_s2: float = documented(2.5, "Horizontal acceleration limit [m/s^2] (assumptions: kinematics)")
    climb_rate_m_s: float = documented(
        3.0, "Climb rate during take-off [m/s] (ArduCopter WPNAV_SPEED_UP default 2.5)"
    )
    descent_rate_m_s: float = documented(
        1.5, "Descent rate during landing [m/s] (ArduCopter LAND_SPEED 0.5-1.5)"
    )
    search_alt_m: float = documented(150.0, "Search altitude above sea level [m] (assumptions: camera)")
    battery_voltage_v: float = documented(
        22.2, "Nominal pack voltage, 6S LiPo [V], only to report mAh and volts"
    )

    @property
    def cruise_speed_m_s(self) -> float:
        return self.cruise_speed_km_h / 3.6

    @property
    def e_th_wh(self) -> float:
        return self.e_th_frac * self.e_max_wh


@dataclass(frozen=True)
class USVParams:
    """Surface vessel: travel energy Eqs. (6)-(8) and its envelope."""

    alpha_wh_m: float = documented(
        0.05, "Travel energy coefficient alpha [Wh/m] of Eq. (7) (assumptions: USV energy)"
    )
    r_es_w: float = documented(
        50.0, "Resistance / hotel load R_es of Eq. (7) as a power [W] (assumptions: USV energy)"
    )
    cruise_speed_m_s: float = documented(5.0, "Cruise speed v_s [m/s] (~10 kn, assumptions: USV)")
    max_speed_m_s: float = documented(7.0, "Speed limit [m/s]")
    max_accel_m_s2: float = documented(0.5, "Acceleration limit [m/s^2]")
    deck_height_m: float = documented(1.0, "Height of the landing/charging pad above sea level [m]")
    battery_wh: float = documented(20000.0, "USV energy store [Wh], large enough that USVs do not run out")


@dataclass(frozen=True)
class ChargerParams:
    """Inductive charging chain of Section 3.3: P_in = V_in I_in, P_boost, P_recv."""

    v_in_v: float = documented(24.0, "Charger input voltage V_in [V] (assumptions: charging)")
    i_in_a: float = documented(10.0, "Charger input current I_in [A] (assumptions: charging)")
    eta_boost: float = documented(0.95, "Boost converter efficiency")
    eta_coupling: float = documented(0.85, "Magnetic coupling efficiency")
    eta_rect: float = documented(0.95, "Rectifier efficiency")

    @property
    def p_in_w(self) -> float:
        return self.v_in_v * self.i_in_a

    @property
    def p_boost_w(self) -> float:
        return self.p_in_w * self.eta_boost

    @property
    def p_recv_w(self) -> float:
        return self.p_boost_w * self.eta_coupling * self.eta_rect


@dataclass(frozen=True)
class CameraParams:
    """Downward UAV camera: the footprint follows from altitude and field of view."""

    hfov_deg: float = documented(90.0, "Horizontal (and vertical) field of view of the nadir camera [deg]")
    detect_p: float = documented(0.9, "Detection probability d (Table 1)")
    false_p: float = documented(0.1, "False-alarm probability f (Table 1)")
    trigger_dist_m: float = documented(
        100.0, "Distance flown between frames [m] (ArduPilot CAM_TRIGG_DIST; one cell)"
    )
    max_period_s: float = documented(30.0, "Longest time between frames while hovering [s]")

    def footprint_m(self, altitude_m: float) -> float:
        """Side of the square ground footprint at ``altitude_m`` [m]."""
        return 2.0 * altitude_m * math.tan(math.radians(self.hfov_deg) / 2.0)


@dataclass(frozen=True)
class USVSensorParams:
    """Short-range, higher-accuracy USV sensor (camera/sonar) used to confirm targets."""

    range_m: float = documented(
        75.0, "Detection radius around the hull [m]: covers a 100 m cell seen from its centre"
    )
    detect_p: float = documented(0.98, "Detection probability")
    false_p: float = documented(0.02, "False-alarm probability")


@dataclass(frozen=True)
class GridParams:
    """The square sea area and its search grid."""

    size_m: float = documented(10_000.0, "Side of the square search area [m] (Section 5.1)")
    cell_m: float = documented(100.0, "Grid cell side [m] (assumptions: grid)")

    @property
    def n_cells(self) -> int:
        n = self.size_m / self.cell_m
        if abs(n - round(n)) > 1e-9:
            raise ValueError("grid.size_m must be a multiple of grid.cell_m")
        return int(round(n))
