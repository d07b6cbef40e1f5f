"""Wind and surface-current fields over the sea area: pure functions of position and time.

A field is the sum of up to three parts, each optional:

* a **mean** vector (north, east) m/s, the same everywhere;
* **eddies**: Gaussian vortices, each a ring of swirl speed ``v(r) = V (r / r0) exp((1 - r^2 / r0^2) / 2)``
  around its centre (peak ``V`` at ``r = r0``, anticlockwise for ``V > 0``), divergence-free, optionally
  translating with a constant velocity;
* a **tidal rotation**: a vector of constant magnitude turning clockwise with the tide's period (the
  rotary tidal current of open shelf seas in the northern hemisphere; 12.42 h for the M2 tide), with a
  phase at t = 0.

:func:`field_at` evaluates it at positions ``[N, 2]`` (north, east) m and a time [s since the search
start]; the returned velocities are ``[N, 2]`` (north, east) m/s, the direction the flow goes towards.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

M2_PERIOD_S = 12.4206 * 3600.0  # the principal lunar semidiurnal tide


@dataclass(frozen=True)
class Eddy:
    north_m: float
    east_m: float
    radius_m: float  # r0, where the swirl is fastest
    speed_m_s: float  # V, the peak swirl speed; > 0 anticlockwise
    drift_north_m_s: float = 0.0  # the centre's own motion
    drift_east_m_s: float = 0.0


@dataclass(frozen=True)
class Field:
    """One wind or current field (see the module docstring)."""

    mean_m_s: tuple[float, float] = (0.0, 0.0)  # (north, east)
    eddies: tuple[Eddy, ...] = ()
    tide_m_s: float = 0.0  # magnitude of the rotating tidal part
    tide_period_s: float = M2_PERIOD_S
    tide_phase_deg: float = 0.0  # compass bearing of the tidal part at t = 0

    def scaled(self, factor: float, turn_deg: float, offset_m_s: tuple[float, float] = (0.0, 0.0)) -> Field:
        """This field with its mean turned by ``turn_deg`` (clockwise), every part scaled by ``factor`` and
        ``offset_m_s`` added to the mean: how a forecast error is applied (docs/assumptions.md, "Drift")."""
        a = math.radians(turn_deg)
        n, e = self.mean_m_s
        rn, re = n * math.cos(a) - e * math.sin(a), n * math.sin(a) + e * math.cos(a)
        eddies = tuple(
            Eddy(x.north_m, x.east_m, x.radius_m, x.speed_m_s * factor, x.drift_north_m_s, x.drift_east_m_s)
            for x in self.eddies
        )
        mean = (factor * rn + offset_m_s[0], factor * re + offset_m_s[1])
        return Field(mean, eddies, self.tide_m_s * factor, self.tide_period_s, self.tide_phase_deg + turn_deg)


def field_at(f: Field, pos_m: np.ndarray, t_s: float) -> np.ndarray:
    """The field's velocity at ``pos_m [N, 2]`` and time ``t_s``: ``[N, 2]`` (north, east) m/s."""
    out = np.empty(pos_m.shape, dtype=np.float64)
    out[:, 0] = f.mean_m_s[0]
    out[:, 1] = f.mean_m_s[1]
    for x in f.eddies:
        dn = pos_m[:, 0] - (x.north_m + x.drift_north_m_s * t_s)
        de = pos_m[:, 1] - (x.east_m + x.drift_east_m_s * t_s)
        q = (dn * dn + de * de) / (x.radius_m * x.radius_m)
        # v(r) / r: the swirl speed over the distance, times the anticlockwise tangent (de, -dn) * r / r
        k = x.speed_m_s / x.radius_m * np.exp(0.5 * (1.0 - q))
        out[:, 0] += k * de
        out[:, 1] -= k * dn
    if f.tide_m_s:
        bearing = math.radians(f.tide_phase_deg) + 2.0 * math.pi * t_s / f.tide_period_s
        out[:, 0] += f.tide_m_s * math.cos(bearing)
        out[:, 1] += f.tide_m_s * math.sin(bearing)
    return out


def field_parts(f: Field, pos_m: np.ndarray, t_s: float) -> tuple[np.ndarray, np.ndarray]:
    """The field split as a forecast error acts on it: ``(uniform [2], eddies [N, 2])``, the mean plus the
    tide (the same everywhere, which an error turns and scales) and the eddies (which it scales). Their
    sum is :func:`field_at`."""
    no_mean = Field((0.0, 0.0), f.eddies)
    here = np.zeros((1, 2))
    uniform = field_at(Field(f.mean_m_s, (), f.tide_m_s, f.tide_period_s, f.tide_phase_deg), here, t_s)[0]
    return uniform, field_at(no_mean, pos_m, t_s)


def random_eddies(
    rng: np.random.Generator, count: int, size_m: float, radius_m: float, speed_m_s: float
) -> tuple[Eddy, ...]:
    """``count`` eddies with centres uniform over the area, radii ``radius_m`` x U(0.6, 1.4), peak speeds
    ``speed_m_s`` x U(0.5, 1.0) and random sense of rotation (a seeded field of mesoscale-like eddies)."""
    out = []
    for _ in range(count):
        n, e = rng.uniform(0.0, size_m, 2)
        r = radius_m * rng.uniform(0.6, 1.4)
        v = speed_m_s * rng.uniform(0.5, 1.0) * (1.0 if rng.random() < 0.5 else -1.0)
        out.append(Eddy(float(n), float(e), float(r), float(v)))
    return tuple(out)
