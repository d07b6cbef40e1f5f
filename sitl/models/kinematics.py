"""Point-mass kinematics with speed and acceleration limits, vertical take-off/landing, deck landing.

Frames: local NED metres about the area origin; horizontal arrays are ``[B, 2]`` as (north, east), altitudes
are metres above sea level (positive up) ``[B]``. Pure functions, numpy or torch.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from seasar.sitl.models._xp import clip, namespace

Array = Any
G_M_S2 = 9.80665


def _norm(v: Array) -> Array:
    """Euclidean norm over the last axis (2-D fast path)."""
    xp = namespace(v)
    if v.shape[-1] == 2:
        return xp.hypot(v[..., 0], v[..., 1])
    return xp.sqrt((v * v).sum(-1))


def _floor(x: Array, lo: float) -> Array:
    """max(x, lo) element-wise for a scalar ``lo``, on numpy or torch."""
    return x.clamp(min=lo) if namespace(x).__name__ == "torch" else np.maximum(x, lo)


def _ceil(x: Array, hi: Array) -> Array:
    """min(x, hi) element-wise; ``hi`` scalar or array."""
    if namespace(x).__name__ == "torch":
        return x.clamp(max=hi) if not hasattr(hi, "shape") else x.minimum(hi)
    return np.minimum(x, hi)


def step_point_mass(
    pos_m: Array, vel_m_s: Array, target_m: Array, max_speed_m_s: Array, max_accel_m_s2: float, dt_s: float
) -> tuple[Array, Array]:
    """Advance one step towards ``target_m`` and stop there. ``[B, D] x3, [B] or scalar -> [B, D], [B, D]``.

    The commanded velocity points at the target with the largest speed that still allows stopping on it at
    ``max_accel_m_s2`` (the discrete-time form of ``sqrt(2 a d)``), capped by ``max_speed_m_s``; the
    velocity then changes by at most ``max_accel_m_s2 * dt_s``. Semi-implicit Euler: position advances with
    the new velocity; the last step lands on the target and stops there (it is then slower than a dt).
    """
    xp = namespace(pos_m)
    delta = target_m - pos_m
    dist = _norm(delta)  # [B]
    unit = delta / _floor(dist, 1e-9)[..., None]
    # Largest speed from which braking at max_accel in steps of dt_s still stops on the target:
    # n (n + 1) / 2 * a dt^2 = d with v = n a dt (the discrete form of v = sqrt(2 a d)).
    a_dt = max_accel_m_s2 * dt_s
    n_steps = xp.sqrt(0.25 + 2.0 * dist / (a_dt * dt_s)) - 0.5
    speed_cmd = _ceil(n_steps * a_dt, max_speed_m_s)
    vel_cmd = unit * speed_cmd[..., None]
    dv = vel_cmd - vel_m_s
    dv_norm = _norm(dv)
    scale = _ceil(a_dt / _floor(dv_norm, 1e-12), 1.0)
    new_vel = vel_m_s + dv * scale[..., None]
    step = new_vel * dt_s
    # Overshoot guard: if the step is longer than the remaining distance along the approach, snap.
    overshoot = _norm(step) >= dist
    new_pos = xp.where(overshoot[..., None], target_m, pos_m + step)
    # On the target: stop, braking by at most a dt this step (any remainder goes the next step).
    speed = _norm(vel_m_s)
    brake = _floor(speed - a_dt, 0.0) / _floor(speed, 1e-12)
    new_vel = xp.where(overshoot[..., None], vel_m_s * brake[..., None], new_vel)
    return new_pos, new_vel


def step_vertical(
    alt_m: Array, target_alt_m: Array, climb_m_s: float, descent_m_s: float, dt_s: float
) -> Array:
    """Move altitude towards ``target_alt_m`` at the climb or descent rate. ``[B] -> [B]``."""
    diff = target_alt_m - alt_m
    return alt_m + clip(diff, -descent_m_s * dt_s, climb_m_s * dt_s)


def deck_landing_step(
    pos_m: Array,
    vel_m_s: Array,
    alt_m: Array,
    deck_pos_m: Array,
    deck_vel_m_s: Array,
    deck_alt_m: float,
    max_speed_m_s: float,
    max_accel_m_s2: float,
    descent_m_s: float,
    dt_s: float,
    capture_radius_m: float = 2.0,
) -> tuple[Array, Array, Array, Array]:
    """One step of landing on a moving deck. ``[B, 2], [B, 2], [B], [B, 2], [B, 2] -> pos, vel, alt, touched``.

    The UAV flies to the point the deck will reach in one step (lead pursuit) with its own limits, matching
    the deck's velocity as it closes; it descends only while within ``capture_radius_m`` horizontally, and it
    touches down (``touched`` true) when it reaches deck height inside that radius. A touched-down UAV is
    placed on the deck and takes the deck's velocity.
    """
    xp = namespace(pos_m)
    lead = deck_pos_m + deck_vel_m_s * dt_s
    # Track in the deck's frame: relative position and velocity, then add the deck motion back.
    rel_pos, rel_vel = step_point_mass(
        pos_m - deck_pos_m,
        vel_m_s - deck_vel_m_s,
        lead * 0.0,
        max_speed_m_s,
        max_accel_m_s2,
        dt_s,
    )
    new_pos = lead + rel_pos
    new_vel = deck_vel_m_s + rel_vel
    err = _norm(new_pos - lead)
    within = err <= capture_radius_m
    new_alt = xp.where(within, step_vertical(alt_m, alt_m * 0 + deck_alt_m, 0.0, descent_m_s, dt_s), alt_m)
    touched = within & (new_alt <= deck_alt_m + 1e-6)
    new_pos = xp.where(touched[..., None], lead, new_pos)
    new_vel = xp.where(touched[..., None], deck_vel_m_s, new_vel)
    return new_pos, new_vel, new_alt, touched


def attitude_from_motion(
    accel_m_s2: Array, vel_m_s: Array, prev_yaw_rad: Array
) -> tuple[Array, Array, Array]:
    """Roll, pitch, yaw [rad] of a multirotor from its horizontal acceleration and velocity (NED).

    A multirotor tilts its thrust vector to accelerate: pitch = -atan(a_forward / g), roll = atan(a_right /
    g) in the body frame of the heading. Yaw follows the velocity when moving faster than 0.5 m/s and holds
    otherwise. ``[B, 2], [B, 2], [B] -> [B] x3``.
    """
    xp = namespace(vel_m_s)
    speed = _norm(vel_m_s)
    yaw = xp.where(speed > 0.5, xp.arctan2(vel_m_s[..., 1], vel_m_s[..., 0]), prev_yaw_rad)
    c, s = xp.cos(yaw), xp.sin(yaw)
    a_fwd = accel_m_s2[..., 0] * c + accel_m_s2[..., 1] * s
    a_right = -accel_m_s2[..., 0] * s + accel_m_s2[..., 1] * c
    pitch = -xp.arctan(a_fwd / G_M_S2)
    roll = xp.arctan(a_right / G_M_S2)
    return roll, pitch, yaw


def track_velocity(vel_m_s: Array, vel_cmd_m_s: Array, max_accel_m_s2: float, dt_s: float) -> Array:
    """Change velocity towards ``vel_cmd_m_s`` by at most ``max_accel_m_s2 * dt_s``. ``[B, D] -> [B, D]``."""
    dv = vel_cmd_m_s - vel_m_s
    scale = _ceil((max_accel_m_s2 * dt_s) / _floor(_norm(dv), 1e-12), 1.0)
    return vel_m_s + dv * scale[..., None]


def limit_speed(vel_m_s: Array, max_speed_m_s: Array) -> Array:
    """Scale velocities ``[B, D]`` down to at most ``max_speed_m_s`` (scalar or ``[B]``)."""
    scale = _ceil(max_speed_m_s / _floor(_norm(vel_m_s), 1e-12), 1.0)
    return vel_m_s * scale[..., None]
