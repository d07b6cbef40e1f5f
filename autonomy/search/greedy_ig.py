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
"""

from __future__ import annotations

import torch

from seasar.autonomy.probmap import cell_entropy_bits, probability
from seasar.autonomy.search.base import SearchObs
from seasar.autonomy.search.features import first_occurrence, look_cells, move

BLOCK_CELLS = 5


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
