"""Bayesian target-probability maps: the log form of Eqs. (2)-(5), detection counts and fusion Eqs. (13)-(14).

State of one map is a pair of integer count grids ``n_pos`` (N(+), times a cell was seen with theta = 1)
and ``n_neg`` (N(-), times seen with theta = 0). With a prior of 0.5 (Q = 0) the log form of Eq. (4)
accumulates to Eq. (14), ``Q = N(+) ln(f/d) + N(-) ln((1-f)/(1-d))``, and ``P = 1 / (1 + exp(Q))``
inverts Eq. (3). Counts, not Q, are what UAVs exchange (Section 4.2.1): the element-wise max of Eq. (13)
over neighbours within R_CM is idempotent, so repeated exchanges never double-count an observation.

Every function takes a leading batch shape ``[...]`` (environments, UAVs) before the ``[H, W]`` grid and
works on numpy arrays and torch tensors alike.
"""

from __future__ import annotations

import math
from typing import Any

from seasar.sitl.models._xp import namespace

Array = Any


def log_odds_step(detect_p: float, false_p: float) -> tuple[float, float]:
    """Eq. (5): the increments of Q for theta = 1 and theta = 0, ``(ln(f/d), ln((1-f)/(1-d)))``."""
    return math.log(false_p / detect_p), math.log((1.0 - false_p) / (1.0 - detect_p))


def q_from_probability(p: Array) -> Array:
    """Eq. (3): Q = ln(1/P - 1)."""
    xp = namespace(p)
    return xp.log(1.0 / p - 1.0)


def probability_from_q(q: Array) -> Array:
    """Inverse of Eq. (3): P = 1 / (1 + exp(Q)), computed without overflow for large |Q|."""
    xp = namespace(q)
    if xp.__name__ == "numpy":
        from scipy.special import expit

        return expit(-q)
    return xp.sigmoid(-q)


def q_update(q: Array, theta: Array, seen: Array, detect_p: float, false_p: float) -> Array:
    """Eq. (4): Q_t = Q_{t-1} + q_t with q_t from Eq. (5), for grids ``q, theta, seen`` of one shape.

    ``theta`` is the observation (bool) and ``seen`` whether the cell was in view this step.
    """
    xp = namespace(q)
    up, down = log_odds_step(detect_p, false_p)
    inc = xp.where(theta, q * 0 + up, q * 0 + down)
    return q + xp.where(seen, inc, q * 0)


def q_from_counts(n_pos: Array, n_neg: Array, detect_p: float, false_p: float) -> Array:
    """Eq. (14): Q = N(+) ln(f/d) + N(-) ln((1-f)/(1-d)), for count grids ``[..., H, W]``."""
    up, down = log_odds_step(detect_p, false_p)
    return n_pos * up + n_neg * down


def probability(n_pos: Array, n_neg: Array, detect_p: float, false_p: float) -> Array:
    """Target probability P of every cell from its counts, ``[..., H, W]`` floats in (0, 1)."""
    q = q_from_counts(n_pos, n_neg, detect_p, false_p)
    xp = namespace(q)
    if xp.__name__ == "numpy":
        q = q.astype("float64")
    else:
        q = q.to(xp.float32)
    return probability_from_q(q)


def scatter_observations(
    n_pos: Array, n_neg: Array, idx: Array, valid: Array, theta: Array
) -> tuple[Array, Array]:
    """Add one step's observations to the counts (numpy: in place when contiguous; torch: new tensors).

    Always use the returned arrays.

    ``n_pos, n_neg [B, H, W]``; ``idx [B, K, 2]`` (row, col) cells in view; ``valid [B, K]``;
    ``theta [B, K]`` bool. A cell seen twice in one step (overlapping views of one batch entry) counts
    twice, as two independent looks.
    """
    xp = namespace(n_pos)
    B, H, W = n_pos.shape
    flat = idx[..., 0] * W + idx[..., 1]  # [B, K]
    pos_inc = (theta & valid).reshape(B, -1)
    neg_inc = ((~theta) & valid).reshape(B, -1)
    if xp.__name__ == "numpy":
        import numpy as np

        rows = np.broadcast_to(np.arange(B)[:, None], flat.shape)
        np_pos = n_pos.reshape(B, H * W)
        np_neg = n_neg.reshape(B, H * W)
        np.add.at(np_pos, (rows, flat), pos_inc.astype(n_pos.dtype))
        np.add.at(np_neg, (rows, flat), neg_inc.astype(n_neg.dtype))
        # reshape is a view for contiguous grids (updated in place) and a copy otherwise: return it.
        return np_pos.reshape(B, H, W), np_neg.reshape(B, H, W)
    p = n_pos.reshape(B, H * W).scatter_add(1, flat, pos_inc.to(n_pos.dtype))
    n = n_neg.reshape(B, H * W).scatter_add(1, flat, neg_inc.to(n_neg.dtype))
    return p.reshape(B, H, W), n.reshape(B, H, W)


def neighbours(pos_m: Array, r_cm_m: float) -> Array:
    """Adjacency within communication range, ``[..., M, 2] -> [..., M, M]`` bool, self included.

    The paper's neighbour set Z_m excludes m itself; Eq. (13) then takes the max with m's own counts, so
    including the diagonal here gives the same result in one reduction.
    """
    n, e = pos_m[..., 0], pos_m[..., 1]
    dn = n[..., :, None] - n[..., None, :]
    de = e[..., :, None] - e[..., None, :]
    return dn * dn + de * de <= r_cm_m * r_cm_m  # per axis: the same sum as over the last axis, cheaper


def fuse_counts(n_pos: Array, n_neg: Array, adjacency: Array) -> tuple[Array, Array]:
    """Eq. (13): each UAV's counts become the element-wise max over itself and its neighbours.

    ``n_pos, n_neg [..., M, H, W]``, ``adjacency [..., M, M]`` bool (row m: whose maps m receives).
    One call is one exchange round; the counts of UAVs out of range are left out.
    """
    xp = namespace(n_pos)
    a = adjacency[..., :, :, None, None]  # [..., M, M, 1, 1]
    # Fill with 0, the identity of max over non-negative counts (-1 would wrap round in unsigned dtypes).
    if xp.__name__ == "numpy":
        zero = n_pos.dtype.type(0)
        src_p = xp.where(a, n_pos[..., None, :, :, :], zero)
        src_n = xp.where(a, n_neg[..., None, :, :, :], zero)
        # own counts always kept (as in the torch branch), even for an adjacency without its diagonal
        return xp.maximum(src_p.max(axis=-3), n_pos), xp.maximum(src_n.max(axis=-3), n_neg)
    # torch: only the linked pairs, one source UAV at a time (no [..., M, M, H, W] temporary; with a limited
    # R_CM most pairs are out of range, so this is several times faster in the batched training envs).
    del a
    m, h, w = n_pos.shape[-3:]
    adj = adjacency.reshape(-1, m, m)
    src_p, src_n = n_pos.reshape(-1, h * w), n_neg.reshape(-1, h * w)  # rows b * M + i
    out_p, out_n = src_p.clone(), src_n.clone()  # the diagonal: a UAV always has its own map
    for j in range(m):
        b, i = (adj[:, :, j] & (xp.arange(m, device=adj.device) != j)).nonzero(as_tuple=True)
        if b.numel() == 0:
            continue
        dst, src = b * m + i, b * m + j  # each receiver once per source, so plain indexing is safe
        out_p[dst] = xp.maximum(out_p[dst], src_p[src])
        out_n[dst] = xp.maximum(out_n[dst], src_n[src])
    return out_p.reshape(n_pos.shape), out_n.reshape(n_neg.shape)


def fuse_all(n_pos: Array, n_neg: Array) -> tuple[Array, Array]:
    """Fleet-wide fusion (every UAV in range of every other), ``[..., M, H, W] -> [..., H, W]``."""
    xp = namespace(n_pos)
    if xp.__name__ == "numpy":
        return n_pos.max(axis=-3), n_neg.max(axis=-3)
    return n_pos.amax(dim=-3), n_neg.amax(dim=-3)


def cell_entropy_bits(p: Array) -> Array:
    """Section 5.2: J = -P log2 P - (1 - P) log2 (1 - P) per cell, in bits (1.0 at P = 0.5)."""
    xp = namespace(p)
    # x log x -> 0 as x -> 0: xlogy keeps P = 0 or 1 exact (float32 rounds P to 1.0 once |Q| > ~17, and a
    # clip at 1 - 1e-12 is 1.0 in float32, which gave 0 * log(0) = nan).
    if xp.__name__ == "numpy":
        from scipy.special import xlogy

        pc = p.clip(0.0, 1.0)
    else:
        xlogy = xp.special.xlogy
        pc = p.clamp(0.0, 1.0)
    return -(xlogy(pc, pc) + xlogy(1 - pc, 1 - pc)) / math.log(2.0)


def map_entropy_bits(p: Array) -> Array:
    """Mean cell entropy of maps ``[..., H, W] -> [...]`` (the map's uncertainty, 1.0 for a blank map)."""
    return (
        cell_entropy_bits(p).mean(axis=(-2, -1))
        if namespace(p).__name__ == "numpy"
        else cell_entropy_bits(p).mean(dim=(-2, -1))
    )


def coverage(n_pos: Array, n_neg: Array) -> Array:
    """Fraction of cells observed at least once, ``[..., H, W] -> [...]``."""
    seen = (n_pos + n_neg) > 0
    xp = namespace(seen)
    if xp.__name__ == "numpy":
        return seen.mean(axis=(-2, -1))
    return seen.float().mean(dim=(-2, -1))
