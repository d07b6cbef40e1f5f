"""Geometry shared by the search env and the search policies: one move, its camera frames, map summaries.

``move`` is the one definition of a decision step's flight (straight towards the waypoint at cruise speed,
at most ``step_m``, clamped into the area) and of the camera frames taken on the way (one every ``cell_m``
flown, the SITL's distance trigger). ``acs_features`` is the observation Eq. (16) of the learned policies,
computed from a :class:`SearchObs`, so the training env and the onboard agent feed the actor the same
vector.
"""

from __future__ import annotations

import functools

import torch

from seasar.autonomy.probmap import probability
from seasar.autonomy.search.base import SearchGrid, SearchObs
from seasar.sitl.models.sensors import cell_of, footprint_cells

LOCAL_CELLS = 11  # side of the egocentric full-resolution crop (cells)
COARSE = ((5, 9), (25, 9))  # (block side in cells, blocks per side) of the egocentric coarse summaries


def move(
    pos_m: torch.Tensor, target_m: torch.Tensor, grid: SearchGrid
) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """One decision step of flight. ``pos_m, target_m [B, 2] -> new_pos [B, 2], frames_m [B, F, 2], dist_m [B]``.

    The UAV flies straight towards ``target_m`` (clamped into the area) for at most ``grid.step_m`` metres.
    ``F = grid.frames_per_step`` frames are taken at equal spacing along the flown segment, the last one at
    the new position (a shorter move takes its F frames closer together; a hover takes them all in place).
    """
    hi = grid.size_m - 1e-3
    tgt = target_m.clamp(0.0, hi)
    delta = tgt - pos_m  # [B, 2]
    dist = delta.norm(dim=-1)  # [B]
    scale = torch.where(dist > grid.step_m, grid.step_m / dist.clamp_min(1e-9), torch.ones_like(dist))
    delta = delta * scale[:, None]
    new_pos = (pos_m + delta).clamp(0.0, hi)
    f = grid.frames_per_step
    frac = torch.arange(1, f + 1, dtype=pos_m.dtype, device=pos_m.device) / f  # [F]
    frames = pos_m[:, None, :] + frac[None, :, None] * delta[:, None, :]  # [B, F, 2]
    return new_pos, frames, dist * scale


def look_cells(frames_m: torch.Tensor, grid: SearchGrid) -> tuple[torch.Tensor, torch.Tensor]:
    """Cells in view over a step's frames. ``[B, F, 2] -> idx [B, F*K, 2], valid [B, F*K]`` (K footprint cells)."""
    b, f, _ = frames_m.shape
    idx, valid = footprint_cells(frames_m.reshape(b * f, 2), grid.cell_m, grid.n_cells, grid.half_cells)
    k = idx.shape[1]
    return idx.reshape(b, f * k, 2), valid.reshape(b, f * k)


def move_looks(frames_m: torch.Tensor, grid: SearchGrid) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """The looks of one move's frames as flat cell ids, each cell's first look marked.

    ``frames_m [B, F, 2]`` as :func:`move` takes them (in order, equally spaced on one segment) ->
    ``flat [B, F*K]`` (row * n_cells + col), ``valid [B, F*K]``, ``first [B, F*K]``: the cells, order and
    validity of :func:`look_cells`, and ``first == first_occurrence(flat, valid)``, found from the geometry
    instead of by sorting. Along a segment the frames' centre cells move monotonically on both axes, so
    the frames that see a given cell are consecutive: a look is that cell's first unless the frame before
    saw it too. (Read from tables over the centre cell and the step between centres: the tensors here are
    small in their last dimension, where torch's broadcasting is slow.)
    """
    b, f, _ = frames_m.shape
    n, h = grid.n_cells, grid.half_cells
    flat_of, valid_of, seen_of, reach = _look_tables(n, h)
    centre = cell_of(frames_m.reshape(b * f, 2), grid.cell_m, n).reshape(b, f, 2)  # [B, F, 2]
    at = (centre[..., 0] * n + centre[..., 1]).reshape(-1)  # [B*F]
    flat = flat_of.index_select(0, at).reshape(b, -1)
    valid = valid_of.index_select(0, at).reshape(b, -1)
    step = (centre[:, 1:] - centre[:, :-1]).clamp(-reach, reach) + reach  # [B, F-1, 2]
    seen = seen_of.index_select(0, (step[..., 0] * (2 * reach + 1) + step[..., 1]).reshape(-1))
    first = valid.clone()
    first[:, flat_of.shape[1] :] &= ~seen.reshape(b, -1)
    return flat, valid, first


@functools.cache
def _look_tables(n: int, h: int) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor, int]:
    """For :func:`move_looks` on an ``n x n`` grid with a ``(2h+1)^2`` footprint: the footprint's cell ids
    (clamped into the grid) ``[n*n, K]`` and validity ``[n*n, K]`` by centre cell, and whether each look is
    in the previous frame's view ``[(2R+1)^2, K]`` by the step (dr, dc) between centres, each clipped to
    ``[-R, R]`` with ``R = 2h + 1`` (any longer step shares no cell). Constants: never modify them."""
    r = torch.arange(-h, h + 1)
    dr, dc = (x.reshape(-1) for x in torch.meshgrid(r, r, indexing="ij"))  # [K], row-major
    cells = torch.arange(n)
    rows = cells.repeat_interleave(n)[:, None] + dr  # [n*n, K]
    cols = cells.repeat(n)[:, None] + dc
    flat = rows.clamp(0, n - 1) * n + cols.clamp(0, n - 1)
    valid = (rows >= 0) & (rows < n) & (cols >= 0) & (cols < n)
    reach = 2 * h + 1
    s = torch.arange(-reach, reach + 1)
    sr = s.repeat_interleave(2 * reach + 1)[:, None]  # [(2R+1)^2, 1]
    sc = s.repeat(2 * reach + 1)[:, None]
    seen = ((dr + sr).abs() <= h) & ((dc + sc).abs() <= h)  # look (dr, dc) of a frame one step (sr, sc) on
    return flat, valid, seen, reach


def first_occurrence(flat: torch.Tensor, valid: torch.Tensor) -> torch.Tensor:
    """``[B, L]`` long cell ids, ``[B, L]`` bool -> ``[B, L]`` bool: valid and the first look at that cell in its row."""
    key = torch.where(valid, flat, torch.full_like(flat, -1))
    s, order = key.sort(dim=-1, stable=True)
    first_sorted = torch.ones_like(s, dtype=torch.bool)
    first_sorted[:, 1:] = s[:, 1:] != s[:, :-1]
    out = torch.zeros_like(first_sorted)
    out.scatter_(1, order, first_sorted)
    return out & valid


def integral_image(x: torch.Tensor) -> torch.Tensor:
    """Summed-area table ``[B, H, W] -> [B, H+1, W+1]`` (float32), zero first row and column."""
    ii = x.float().cumsum(-1).cumsum(-2)
    return torch.nn.functional.pad(ii, (1, 0, 1, 0))


def box_sums(ii: torch.Tensor, r0: torch.Tensor, c0: torch.Tensor, side: int) -> torch.Tensor:
    """Sums over the boxes ``[r0, r0+side) x [c0, c0+side)`` cut to the grid. ``ii [B, H+1, W+1]``, ``r0, c0 [B, Q]``."""
    b, hp, wp = ii.shape
    r_lo, r_hi = r0.clamp(0, hp - 1), (r0 + side).clamp(0, hp - 1)
    c_lo, c_hi = c0.clamp(0, wp - 1), (c0 + side).clamp(0, wp - 1)
    flat = ii.reshape(b, hp * wp)

    def at(r: torch.Tensor, c: torch.Tensor) -> torch.Tensor:
        return flat.gather(1, r * wp + c)

    return at(r_hi, c_hi) - at(r_lo, c_hi) - at(r_hi, c_lo) + at(r_lo, c_lo)


def feature_dim(fleet_size: int) -> int:
    """Length of the ``acs_features`` vector for a fleet of ``fleet_size`` UAVs."""
    return 4 + 3 * max(fleet_size - 1, 0) + 2 * LOCAL_CELLS * LOCAL_CELLS + sum(n * n for _, n in COARSE)


def crop_cells(centre: torch.Tensor, n: int, h: int, w: int) -> tuple[torch.Tensor, torch.Tensor]:
    """The cells of egocentric ``n x n`` crops of ``h x w`` maps around ``centre [B, 2]`` (row, col), row-major:
    flat ids ``[B, n*n]`` (clamped into the map) and whether each is inside ``[B, n*n]``."""
    b = centre.shape[0]
    r = torch.arange(n, device=centre.device) - n // 2
    rr, cc = centre[:, 0:1] + r, centre[:, 1:2] + r  # [B, n] each (separable: broadcast once at the end)
    inside = (((rr >= 0) & (rr < h))[:, :, None] & ((cc >= 0) & (cc < w))[:, None, :]).reshape(b, -1)
    flat = ((rr.clamp(0, h - 1) * w)[:, :, None] + cc.clamp(0, w - 1)[:, None, :]).reshape(b, -1)
    return flat, inside


def crop(x: torch.Tensor, centre: torch.Tensor, n: int) -> torch.Tensor:
    """Egocentric ``n x n`` crops of maps ``x [B, h, w]`` around ``centre [B, 2]`` (row, col); 0 outside. ``-> [B, n*n]``."""
    b, h, w = x.shape
    flat, inside = crop_cells(centre, n, h, w)
    vals = x.reshape(b, h * w).gather(1, flat)
    return torch.where(inside, vals, torch.zeros_like(vals))


def acs_features(obs: SearchObs, unseen_blocks: torch.Tensor | None = None) -> torch.Tensor:
    """Observation Eq. (16) for the learned policies. ``SearchObs -> [E, M, feature_dim(fleet_size)]`` float32.

    Per UAV: own position / size, energy used (``energy_used_wh / 100``), step / T (4); each peer slot's
    position relative to the UAV over R_CM and an in-range flag (3 per slot); an egocentric 11 x 11 crop of
    the UAV's own fused map with two channels, *unseen* (1 where N(+) + N(-) = 0) and *suspect* (1 where
    P > 0.5), cells outside the area reading 0 in both; two coarse summaries centred on the UAV's block,
    the unseen fraction of 9 x 9 blocks of 5 x 5 cells (4.5 km) and of 9 x 9 blocks of 25 x 25 cells
    (22.5 km, the whole area from anywhere), blocks outside the area reading 0.

    ``unseen_blocks [E*M, h', w']``, if given, is the first of those: the unseen fraction of each map's
    ``COARSE[0][0]``-cell blocks exactly as ``avg_pool2d`` gives it (``ceil_mode``), kept up to date by a
    caller that can (the training env); otherwise it is pooled here from the whole maps.

    On a SAR case (``obs.poc`` given) the map the features read is the predicted probability of containment
    of an undetected survivor instead of the unseen cells: the crop's first channel and the coarse summaries
    are the POC over its largest value in the UAV's map (cells, then blocks), in [0, 1] like the unseen
    fraction they replace.
    """
    g = obs.grid
    e, m, h, w = obs.n_pos.shape
    b = e * m
    pos = obs.pos_m.reshape(b, 2)
    own = torch.cat(
        [
            pos / g.size_m,
            (obs.energy_used_wh.reshape(b, 1) / 100.0),
            torch.full((b, 1), obs.step / g.episode_steps, dtype=pos.dtype, device=pos.device),
        ],
        -1,
    )  # [B, 4]
    rel = (obs.peers_pos_m - obs.pos_m[:, :, None, :]) / g.r_cm_m  # [E, M, P, 2]
    valid = obs.peers_valid[..., None].float()
    peers = torch.cat([rel * valid, valid], -1).reshape(b, -1)  # [B, 3P]

    centre = cell_of(pos, g.cell_m, g.n_cells)  # [B, 2]
    flat, inside = crop_cells(centre, LOCAL_CELLS, h, w)

    def per_uav(maps: torch.Tensor) -> torch.Tensor:
        """``maps [E, M, H, W]`` at each UAV's crop cells, ``[B, K]``; one map per environment when the UAVs
        share it (an expanded view, as the batched drift env gives)."""
        if m > 1 and maps.stride(1) == 0:
            return maps[:, 0].reshape(e, h * w).gather(1, flat.view(e, -1)).view(b, -1)
        return maps.reshape(b, h * w).gather(1, flat)

    zero = torch.zeros((), dtype=obs.n_pos.dtype, device=obs.n_pos.device)
    cp = torch.where(inside, per_uav(obs.n_pos), zero)
    cn = torch.where(inside, per_uav(obs.n_neg), zero)
    crop_s = (probability(cp, cn, g.detect_p, g.false_p) > 0.5).float() * (cp + cn > 0)
    coarse = []
    if obs.poc is not None:  # a SAR case: the POC, relative to its largest value
        shared = m > 1 and obs.poc.stride(1) == 0  # pooled once per environment then
        poc = (obs.poc[:, :1] if shared else obs.poc).float()
        rel = poc / poc.amax((2, 3), keepdim=True).clamp_min(1e-30)
        crop_u = torch.where(inside, per_uav(rel.expand(e, m, h, w)), torch.zeros((), dtype=rel.dtype))
        first = COARSE[0][0]
        blocks = torch.nn.functional.avg_pool2d(poc.reshape(-1, 1, h, w), first, stride=first, ceil_mode=True)
        blocks = blocks / blocks.amax((2, 3), keepdim=True).clamp_min(1e-30)
        if shared:
            blocks = blocks.repeat_interleave(m, 0)
    else:
        crop_u = (inside & ((cp + cn) == 0)).to(torch.float32)  # unseen, 0 outside
        if unseen_blocks is None:
            unseen = ((obs.n_pos + obs.n_neg) == 0).to(torch.float32).reshape(b, 1, h, w)
            first = COARSE[0][0]
            blocks = torch.nn.functional.avg_pool2d(unseen, first, stride=first, ceil_mode=True)
        else:
            blocks = unseen_blocks[:, None]  # [B, 1, h', w']
    done = COARSE[0][0]  # blocks pooled in stages (5 x 5 cells, then 5 x 5 of those)
    for k, (side, n) in enumerate(COARSE):
        if k:
            step = side // done
            blocks = torch.nn.functional.avg_pool2d(
                blocks, step, stride=step, ceil_mode=True
            )  # unseen fraction
            done = side
        coarse.append(crop(blocks[:, 0], centre // side, n))
    out = torch.cat([own, peers, crop_u, crop_s, *coarse], -1)
    return out.reshape(e, m, -1).float()
