"""The paper's models against numbers worked out by hand from its equations (Table 1 + assumptions)."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch

from seasar.sitl.models import (
    CameraParams,
    ChargerParams,
    UAVParams,
    USVParams,
    charging_urgency,
    footprint_cells,
    footprint_half_cells,
    harvested_energy_wh,
    observe,
    residual_energy_wh,
    step_point_mass,
    targets_in_cells,
    uav_endurance_s,
    uav_energy_step_wh,
    uav_flight_power_w,
    uav_power_w,
    usv_energy_step_wh,
    usv_fleet_energy_wh,
    usv_travel_distance_m,
)

U = UAVParams()


def test_hover_power_is_blade_plus_induced():
    # Eq. (9) at v = 0: P0 (1 + 0) + Py (sqrt(1) - 0)^(1/2) + 0 = 79.8563 + 88.6279.
    assert uav_flight_power_w(np.array([0.0]), U)[0] == pytest.approx(168.4842, abs=1e-4)


def test_power_at_40_km_h_by_hand():
    v = 40.0 / 3.6  # 11.1111 m/s
    blade = 79.8563 * (1 + 3 * v**2 / 120.0**2)  # 81.9103 W
    induced = 88.6279 * math.sqrt(math.sqrt(1 + v**4 / (4 * 4.03**4)) - v**2 / (2 * 4.03**2))  # 32.0375 W
    parasite = 0.5 * 0.6 * 1.225 * 0.05 * 0.18 * v**3  # 4.5370 W
    assert blade == pytest.approx(81.9103, abs=1e-3)
    assert parasite == pytest.approx(4.5370, abs=1e-4)
    expected = blade + induced + parasite
    assert expected == pytest.approx(118.3225, abs=1e-3)
    assert uav_flight_power_w(np.array([v]), U)[0] == pytest.approx(expected, rel=1e-12)
    # With the fixed communication power of Eq. (10):
    assert uav_power_w(np.array([v]), U)[0] == pytest.approx(expected + 5.0, rel=1e-12)


def test_power_curve_has_its_bucket_below_hover():
    v = np.linspace(0, 25, 251)
    p = uav_flight_power_w(v, U)
    i = int(np.argmin(p))
    assert 5.0 < v[i] < 20.0  # minimum-power speed of a rotorcraft lies between hover and max speed
    assert p[i] < p[0] and p[-1] > p[i]


def test_energy_step_is_power_times_time_and_gated_by_airborne():
    v = np.array([U.cruise_speed_m_s, U.cruise_speed_m_s])
    e = uav_energy_step_wh(v, np.array([1.0, 0.0]), 3600.0, U)
    assert e[0] == pytest.approx(123.3225, abs=1e-3)  # one hour at 123.32 W is 123.32 Wh
    assert e[1] == 0.0


def test_endurance_on_a_full_pack():
    # 97.58 Wh at 123.32 W: 0.7913 h = 47.5 min; to E_th (80 % usable): 38.0 min.
    assert uav_endurance_s(U.cruise_speed_m_s, U) / 60 == pytest.approx(47.475, abs=0.01)
    assert uav_endurance_s(U.cruise_speed_m_s, U, 0.8) / 60 == pytest.approx(37.98, abs=0.01)


def test_charging_chain_by_hand():
    c = ChargerParams()
    assert c.p_in_w == 240.0  # 24 V x 10 A
    assert c.p_boost_w == pytest.approx(228.0)  # x 0.95
    assert c.p_recv_w == pytest.approx(184.11)  # x 0.85 x 0.95
    # One hour on the pad: E_har = P_recv x 1 h.
    assert harvested_energy_wh(np.array([1.0]), 3600.0, c)[0] == pytest.approx(184.11)


def test_residual_energy_clamps_at_e_max():
    prev = np.array([90.0, 50.0, 97.58])
    har = np.array([10.0, 10.0, 5.0])
    out = residual_energy_wh(prev, har, np.zeros(3), U)  # Eq. (11)
    np.testing.assert_allclose(out, [97.58, 60.0, 97.58])


def test_residual_energy_subtracts_draw_and_never_goes_negative():
    out = residual_energy_wh(np.array([10.0, 1.0]), np.zeros(2), np.array([2.5, 3.0]), U)
    np.testing.assert_allclose(out, [7.5, 0.0])


def test_urgency_eq_12():
    e_th = 0.2 * 97.58
    z = charging_urgency(np.array([e_th, 97.58, 50.0]), U)
    np.testing.assert_allclose(z, [1.0, 0.2, 1 - (50.0 - e_th) / 97.58])


def test_usv_energy_eqs_6_to_8():
    p = USVParams()
    d = usv_travel_distance_m(np.array([[30.0, 40.0]]), np.array([[0.0, 0.0]]))  # Eq. (6): 50 m
    assert d[0] == pytest.approx(50.0)
    e = usv_energy_step_wh(d, 60.0, p)  # Eq. (7): 0.05 Wh/m x 50 m + 50 W x 60 s
    assert e[0] == pytest.approx(2.5 + 50.0 * 60 / 3600)
    assert usv_fleet_energy_wh(np.ones((10, 3))) == 30.0  # Eq. (8) sums slots and USVs


def test_camera_footprint_follows_altitude_and_fov():
    cam = CameraParams()
    assert cam.footprint_m(150.0) == pytest.approx(300.0)  # 2 h tan(45 deg)
    assert footprint_half_cells(300.0, 100.0) == 1  # 3 x 3 cells
    assert footprint_half_cells(500.0, 100.0) == 2  # 5 x 5 cells
    assert footprint_half_cells(150.0, 100.0) == 0  # 1 cell


def test_footprint_cells_and_grid_edges():
    idx, valid = footprint_cells(np.array([[150.0, 150.0], [50.0, 9950.0]]), 100.0, 100, 1)
    assert idx.shape == (2, 9, 2)
    assert valid[0].all()
    assert {tuple(c) for c in idx[0]} == {(r, c) for r in range(3) for c in range(3)}
    assert valid[1].sum() == 4  # corner cell: only 2 x 2 of the 3 x 3 block lies inside the grid


def test_observation_model_frequencies():
    rng = np.random.default_rng(1)
    n = 200_000
    present = np.zeros((1, n), dtype=bool)
    present[0, : n // 2] = True
    theta = observe(present, rng.random((1, n)), 0.9, 0.1)
    assert theta[0, : n // 2].mean() == pytest.approx(0.9, abs=0.005)  # d
    assert theta[0, n // 2 :].mean() == pytest.approx(0.1, abs=0.005)  # f


def test_targets_in_cells():
    idx = np.array([[[0, 0], [5, 7], [2, 2]]])
    hit = targets_in_cells(np.array([[5, 7]]), idx)
    assert hit.tolist() == [[False, True, False]]
    assert not targets_in_cells(np.zeros((0, 2), dtype=int), idx).any()


def test_point_mass_respects_limits_and_arrives():
    pos, vel = np.zeros((1, 2)), np.zeros((1, 2))
    target = np.array([[1000.0, 0.0]])
    speeds, accels = [], []
    for _ in range(2000):
        new_pos, new_vel = step_point_mass(pos, vel, target, 11.0, 2.0, 0.1)
        accels.append(np.linalg.norm(new_vel - vel) / 0.1)
        speeds.append(np.linalg.norm(new_vel))
        pos, vel = new_pos, new_vel
        if np.allclose(pos, target) and np.allclose(vel, 0):
            break
    assert np.allclose(pos, target) and np.allclose(vel, 0)
    assert max(speeds) <= 11.0 + 1e-9
    assert max(accels) <= 2.0 + 1e-6
    # Accelerate 5.5 s, cruise, brake 5.5 s: about 1000/11 + 5.5 s = 96 s.
    assert 90 <= len(speeds) * 0.1 <= 100


def test_models_agree_on_numpy_and_torch():
    v = np.array([0.0, 5.0, 11.1, 20.0])
    np.testing.assert_allclose(
        uav_flight_power_w(torch.tensor(v), U).numpy(), uav_flight_power_w(v, U), rtol=1e-12
    )
    e = np.array([10.0, 90.0])
    np.testing.assert_allclose(
        residual_energy_wh(torch.tensor(e), torch.tensor([20.0, 20.0]), torch.zeros(2), U).numpy(),
        residual_energy_wh(e, np.array([20.0, 20.0]), np.zeros(2), U),
    )
    idx_n, val_n = footprint_cells(np.array([[150.0, 9950.0]]), 100.0, 100, 1)
    idx_t, val_t = footprint_cells(torch.tensor([[150.0, 9950.0]]), 100.0, 100, 1)
    np.testing.assert_array_equal(idx_n, idx_t.numpy())
    np.testing.assert_array_equal(val_n, val_t.numpy())
