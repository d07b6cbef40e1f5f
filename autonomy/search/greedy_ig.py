"""Greedy information gain: fly where the expected entropy reduction of the fused map per distance is largest.

For every cell of the UAV's own fused map, the expected reduction of its entropy (Section 5.2's J, in
bits) from one more look is ``H(P) - [p1 H(P|theta=1) + (1 - p1) H(P|theta=0)]`` with
``p1 = P d + (1 - P) f``; an unseen cell (P = 0.5) is worth 0.53 bits at d = 0.9, f = 0.1.

Two tiers per decision step:

1. *Local*: of the ``n_headings`` full-length moves, take the one whose camera frames (the env's and the
   SITL's frames, ``features.move``) gain most per metre flown; keeping the previous heading wins ties, so
   open water is swept in straight lines.
2. *Far*: when no local move gains at least ``min_gain_bits`` (the neighbourhood is exhausted), fly towards
   the block of 5 x 5 cells with the largest gain / (distance + one step), among the blocks nearer to this
   UAV than to any peer it can hear (a Voronoi split of the remaining work, so UAVs in range do not chase
   the same hole).

On a SAR case (``obs.poc`` given, drifting survivors) the gain of a look at a cell is the probability of
success it adds, ``d x POC``: the chance that a survivor is there and the camera reports it. Per heading the
policy sums that gain along a straight ray, in footprint-sized boxes, over horizons of 1, 2, 4 and 8 steps,
and scores the heading by the best gain per step among the horizons (so a mass a few steps away pulls as
much as the cells just ahead); boxes nearer to a peer it hears than to itself count for that peer. When no
ray reaches any mass it heads for the drifted datum.
"""

from __future__ import annotations

import math

import torch

from seasar.autonomy.probmap import cell_entropy_bits, probability
from seasar.autonomy.search.base import SearchGrid, SearchObs
from seasar.autonomy.search.features import box_sums, first_occurrence, integral_image, look_cells, move

BLOCK_CELLS = 5
HORIZONS = (1, 2, 4, 8)  # decision steps a POC ray looks ahead


def expected_gain_bits(
    n_pos: torch.Tensor, n_neg: torch.Tensor, detect_p: float, false_p: float
) -> torch.Tensor:
    """Expected entropy reduction [bits] of one more look at each cell, ``[..., H, W] -> [..., H, W]``."""
    p = probability(n_pos, n_neg, detect_p, false_p)
    p1 = p * detect_p + (1 - p) * false_p
    post1 = p * detect_p / p1
    post0 = p * (1 - detect_p) / (1 - p1)
    return cell_entropy_bits(p) - p1 * cell_entropy_bits(post1) - (1 - p1) * cell_entropy_bits(post0)


class GreedyIGPolicy:
    """See the module docstring. State: the previous heading of each UAV (tie-break)."""

    def __init__(self, min_gain_bits: float = 1.5) -> None:
        self.min_gain_bits = min_gain_bits
        self.prev = torch.zeros(0, dtype=torch.long)

    def reset(self, obs: SearchObs) -> None:
        self.prev = torch.zeros(obs.pos_m.shape[:2], dtype=torch.long)

    def act(self, obs: SearchObs) -> torch.Tensor:
        if obs.poc is not None:
            return self._act_poc(obs)
        g = obs.grid
        e, m, h, w = obs.n_pos.shape
        b = e * m
        gain = expected_gain_bits(obs.n_pos, obs.n_neg, g.detect_p, g.false_p).reshape(b, h * w)  # [B, HW]
        pos = obs.pos_m.reshape(b, 2)
        heads = g.headings().to(pos)  # [A, 2]
        a = heads.shape[0]
        tgt = pos[:, None, :] + g.step_m * heads[None, :, :]  # [B, A, 2]
        _, frames, dist = move(pos.repeat_interleave(a, 0), tgt.reshape(b * a, 2), g)
        idx, valid = look_cells(frames, g)  # [B*A, L, 2]
        flat = idx[..., 0] * w + idx[..., 1]
        first = first_occurrence(flat, valid)
        looks = gain.repeat_interleave(a, 0).gather(1, flat) * first  # [B*A, L]
        local = looks.sum(-1).reshape(b, a)  # [B, A] bits
        per_m = local / dist.reshape(b, a).clamp_min(1.0)
        per_m = per_m + 1e-6 * (torch.arange(a)[None, :] == self.prev.reshape(b, 1)).float()
        best = per_m.argmax(-1)  # [B]
        best_gain = local.gather(1, best[:, None])[:, 0]
        local_wp = tgt[torch.arange(b), best]  # [B, 2]

        # Far tier: blocks of BLOCK_CELLS x BLOCK_CELLS cells, Voronoi among the peers heard.
        nb = h // BLOCK_CELLS
        block_gain = gain.reshape(b, nb, BLOCK_CELLS, nb, BLOCK_CELLS).sum((2, 4)).reshape(b, nb * nb)
        centres_1d = (torch.arange(nb, dtype=pos.dtype) + 0.5) * BLOCK_CELLS * g.cell_m
        cn, ce = torch.meshgrid(centres_1d, centres_1d, indexing="ij")
        centres = torch.stack([cn.reshape(-1), ce.reshape(-1)], -1)  # [NB, 2]
        d_self = (centres[None] - pos[:, None]).norm(dim=-1)  # [B, NB]
        peers = obs.peers_pos_m.reshape(b, -1, 2)
        pv = obs.peers_valid.reshape(b, -1)
        d_peer = (centres[None, None] - peers[:, :, None]).norm(dim=-1)  # [B, P, NB]
        d_peer = torch.where(pv[..., None], d_peer, torch.full_like(d_peer, float("inf")))
        mine = d_self <= d_peer.amin(1) if peers.shape[1] else torch.ones_like(d_self, dtype=torch.bool)
        score = block_gain / (d_self + g.step_m)
        score = torch.where(mine & (block_gain > 0.05), score, score - 1e6)
        far_wp = centres[score.argmax(-1)]

        use_local = best_gain >= self.min_gain_bits
        wp = torch.where(use_local[:, None], local_wp, far_wp)
        self.prev = torch.where(use_local, best, self.prev.reshape(b)).reshape(e, m)
        return wp.reshape(e, m, 2)

    def _act_poc(self, obs: SearchObs) -> torch.Tensor:
        """Headings by POS gained along rays (the module docstring's SAR case)."""
        e, m = obs.pos_m.shape[:2]
        pos = obs.pos_m.reshape(e * m, 2)
        heads = obs.grid.headings().to(pos)
        score = ray_scores(poc_ray_cum(obs, pos), obs)
        score = score + 1e-9 * (torch.arange(heads.shape[0])[None, :] == self.prev.reshape(-1, 1)).float()
        best = score.argmax(-1)
        wp = pos + obs.grid.step_m * heads[best]
        if obs.sar is not None:  # nothing within reach: towards the drifted datum
            datum = obs.sar.datum_m[:, None, :].expand(e, m, 2).reshape(e * m, 2).to(pos)
            wp = torch.where((score.amax(-1) > 1e-7)[:, None], wp, datum)
        self.prev = best.reshape(e, m)
        return wp.reshape(e, m, 2)


def poc_ray_cum(obs: SearchObs, pos: torch.Tensor) -> torch.Tensor:
    """POS gained along a straight ray from ``pos`` [B = E*M, 2] per heading, cumulated over footprint-sized
    boxes, ``[B, A, J]``; a box nearer to a peer the slot hears than to ``pos`` counts for that peer."""
    assert obs.poc is not None
    g = obs.grid
    e, m, h, w = obs.poc.shape
    b = e * m
    heads = g.headings().to(pos)  # [A, 2]
    a = heads.shape[0]
    side = 2 * g.half_cells + 1  # a footprint, in cells
    foot = side * g.cell_m
    n_pts = ray_points(g)
    dist = (torch.arange(n_pts, dtype=pos.dtype) + 0.5) * foot  # [J] along the ray
    pts = pos[:, None, None, :] + dist[None, None, :, None] * heads[None, :, None, :]  # [B, A, J, 2]
    inside = ((pts >= 0) & (pts < g.size_m)).all(-1)
    ii = integral_image(g.detect_p * obs.poc.reshape(b, h, w))
    cell = torch.floor(pts / g.cell_m).long() - g.half_cells  # the box's low corner
    gain = box_sums(ii, cell[..., 0].reshape(b, -1), cell[..., 1].reshape(b, -1), side).reshape(b, a, n_pts)
    gain = torch.where(inside, gain, torch.zeros_like(gain))
    peers = obs.peers_pos_m.reshape(b, -1, 2)
    if peers.shape[1]:
        pv = obs.peers_valid.reshape(b, -1)
        d_peer = (pts[:, :, :, None, :] - peers[:, None, None, :, :]).norm(dim=-1)  # [B, A, J, P]
        d_peer = torch.where(pv[:, None, None, :], d_peer, torch.full_like(d_peer, float("inf")))
        gain = torch.where(dist[None, None, :] <= d_peer.amin(-1), gain, torch.zeros_like(gain))
    return gain.cumsum(-1)


def ray_points(g: SearchGrid) -> int:
    """Footprint-sized boxes along a ray of ``max(HORIZONS)`` decision steps."""
    return int(math.ceil(max(HORIZONS) * g.step_m / ((2 * g.half_cells + 1) * g.cell_m)))


def ray_index(g: SearchGrid, k: int) -> int:
    """The last box of a ray within ``k`` decision steps (an index into :func:`poc_ray_cum`'s last axis)."""
    return min(ray_points(g), int(math.ceil(k * g.step_m / ((2 * g.half_cells + 1) * g.cell_m)))) - 1


def ray_scores(cum: torch.Tensor, obs: SearchObs) -> torch.Tensor:
    """Each heading's best POS gain per decision step among the horizons, ``[B, A, J] -> [B, A]``."""
    return torch.stack([cum[:, :, ray_index(obs.grid, k)] / k for k in HORIZONS], -1).amax(-1)
