"""The SCS observation, Eq. (30), as one batched torch function used by the training env and the onboard
SCS scheduler alike (what is trained is what flies).

Per USV i (``OBS_DIM`` = 39 numbers, all O(1)):

- own (6): position scaled to [-1, 1] over the area, Psi_i (deck occupied, Eq. (29)), time until the deck
  is free / 1800 s (clipped at 2), last E_cost_i (Eq. (7)) / the cost of a full-speed slot, and whether a
  request is assigned to it;
- neighbours p'_u (2 x 3): relative position / R_CU and a presence flag of the two nearest other USVs
  within R_CU (Table 1: 100 m), zero otherwise;
- the UAV assigned to it (6): relative position / 5 km, distance / 5 km, urgency zeta_m (Eq. (12)),
  presence flag (the lowest-energy one if several), waiting-on-the-water flag;
- the ``N_UAV_SLOTS`` = 3 most urgent other UAVs not on a deck (3 x 7): relative position / 5 km, zeta_m,
  requesting flag, assigned-to-another-USV flag, presence flag, waiting-on-the-water flag.

The on-water flags (this project's addition to Eq. (30), docs/assumptions.md) tell a UAV that has landed
to wait, which the USV must reach, from one that flies to the USV itself.

The size does not depend on the number of UAVs or USVs, so one policy serves every fleet size of
Figs. 7 and 8.
"""

from __future__ import annotations

import torch

N_NEIGHBOURS = 2
N_UAV_SLOTS = 3
ASSIGNED_W = 6  # width of the assigned-UAV block
SLOT_W = 7  # width of one other-UAV slot
ASSIGNED_AT = 6 + 3 * N_NEIGHBOURS  # where the assigned-UAV block starts
SLOTS_AT = ASSIGNED_AT + ASSIGNED_W  # where the first other-UAV slot starts
OBS_DIM = SLOTS_AT + SLOT_W * N_UAV_SLOTS
POS_SCALE_M = 5000.0


def scs_observation(
    usv_pos_m: torch.Tensor,
    usv_occupied: torch.Tensor,
    usv_free_s: torch.Tensor,
    usv_cost_frac: torch.Tensor,
    uav_pos_m: torch.Tensor,
    uav_urgency: torch.Tensor,
    uav_visible: torch.Tensor,
    uav_requesting: torch.Tensor,
    uav_assigned: torch.Tensor,
    area_m: float,
    r_cu_m: float,
    uav_on_water: torch.Tensor | None = None,
) -> torch.Tensor:
    """``[B,N,2], [B,N], [B,N], [B,N], [B,M,2], [B,M], [B,M] bool, [B,M] bool, [B,M] long -> [B,N,OBS_DIM]``.

    ``uav_visible`` marks active UAVs not on a deck (docked UAVs are the deck's business, Psi);
    ``uav_assigned`` holds the USV index serving each UAV (-1 none); ``usv_cost_frac`` is E_cost / full-speed
    E_cost; ``uav_on_water`` (``[B,M]`` bool, None = nobody) marks UAVs waiting on the water.
    """
    b, n, _ = usv_pos_m.shape
    m = uav_pos_m.shape[1]
    dev = usv_pos_m.device
    f32 = usv_pos_m.dtype
    idx_n = torch.arange(n, device=dev)

    # own [B, N, 6]
    mine = (uav_assigned[:, None, :] == idx_n[None, :, None]) & uav_visible[:, None, :]  # [B, N, M]
    own = torch.cat(
        [
            usv_pos_m / area_m * 2.0 - 1.0,
            usv_occupied.to(f32)[..., None],
            (usv_free_s / 1800.0).clamp(0.0, 2.0)[..., None],
            usv_cost_frac.clamp(0.0, 2.0)[..., None],
            mine.any(-1).to(f32)[..., None],
        ],
        dim=-1,
    )

    # neighbours within R_CU [B, N, 2*3]
    rel_u = usv_pos_m[:, None, :, :] - usv_pos_m[:, :, None, :]  # [B, N(i), N(j), 2], j relative to i
    d_u = rel_u.norm(dim=-1) + torch.eye(n, device=dev)[None] * 1e9  # exclude self
    near = d_u <= r_cu_m
    k_nb = min(N_NEIGHBOURS, max(n - 1, 0))
    nb = torch.zeros(b, n, N_NEIGHBOURS, 3, dtype=f32, device=dev)
    if k_nb > 0:
        dist_k, j_k = torch.topk(d_u, k_nb, dim=-1, largest=False)  # [B, N, k]
        rel_k = torch.gather(rel_u, 2, j_k[..., None].expand(-1, -1, -1, 2))
        ok = torch.gather(near, 2, j_k)
        nb[:, :, :k_nb, :2] = rel_k / r_cu_m * ok[..., None]
        nb[:, :, :k_nb, 2] = ok.to(f32)

    # UAVs relative to each USV [B, N, M, 2]
    rel = (uav_pos_m[:, None, :, :] - usv_pos_m[:, :, None, :]) / POS_SCALE_M
    z = uav_urgency[:, None, :].expand(b, n, m)
    water = torch.zeros(b, m, dtype=torch.bool, device=dev) if uav_on_water is None else uav_on_water.bool()
    w = water[:, None, :].expand(b, n, m).to(f32)

    # the assigned UAV (lowest energy = highest urgency among mine)
    score_a = torch.where(mine, z, torch.full_like(z, -1e9))
    best = score_a.argmax(-1)  # [B, N]
    has = mine.any(-1)
    rel_a = torch.gather(rel, 2, best[..., None, None].expand(-1, -1, 1, 2))[:, :, 0]  # [B, N, 2]
    z_a = torch.gather(z, 2, best[..., None])[..., 0]
    hf = has.to(f32)
    w_a = torch.gather(w, 2, best[..., None])[..., 0] * hf
    asg = torch.cat(
        [
            rel_a * hf[..., None],
            (rel_a.norm(dim=-1) * hf)[..., None],
            (z_a * hf)[..., None],
            hf[..., None],
            w_a[..., None],
        ],
        dim=-1,
    )

    # the most urgent other visible UAVs, requesting ones first
    chosen = torch.zeros(b, n, m, dtype=torch.bool, device=dev)
    if m > 0:
        chosen.scatter_(2, best[..., None], has[..., None])
    vis = uav_visible[:, None, :].expand(b, n, m) & ~chosen
    req = uav_requesting[:, None, :].expand(b, n, m)
    score = torch.where(vis, z + 10.0 * req.to(f32), torch.full_like(z, -1e9))
    slots = torch.zeros(b, n, N_UAV_SLOTS, SLOT_W, dtype=f32, device=dev)
    k_u = min(N_UAV_SLOTS, m)
    if k_u > 0:
        top_s, top_j = torch.topk(score, k_u, dim=-1)  # [B, N, k]
        ok = (top_s > -1e8).to(f32)
        rel_t = torch.gather(rel, 2, top_j[..., None].expand(-1, -1, -1, 2))
        other = uav_assigned[:, None, :].expand(b, n, m)
        other = (other >= 0) & (other != idx_n[None, :, None])
        slots[:, :, :k_u, :2] = rel_t * ok[..., None]
        slots[:, :, :k_u, 2] = torch.gather(z, 2, top_j) * ok
        slots[:, :, :k_u, 3] = torch.gather(req, 2, top_j).to(f32) * ok
        slots[:, :, :k_u, 4] = torch.gather(other, 2, top_j).to(f32) * ok
        slots[:, :, :k_u, 5] = ok
        slots[:, :, :k_u, 6] = torch.gather(w, 2, top_j) * ok
    return torch.cat([own, nb.reshape(b, n, -1), asg, slots.reshape(b, n, -1)], dim=-1)


def reference_unit(obs: torch.Tensor) -> torch.Tensor:
    """The bearing an action is measured from, ``[B, N, OBS_DIM] -> [B, N, 2]`` unit (north, east).

    Towards the assigned UAV if there is one, else towards the most urgent visible UAV, else north. Read
    from the observation itself so the env and the onboard scheduler decode actions identically.
    """
    a0, o0 = ASSIGNED_AT, SLOTS_AT
    rel_a, has_a = obs[..., a0 : a0 + 2], obs[..., a0 + 4 : a0 + 5]
    rel_o, has_o = obs[..., o0 : o0 + 2], obs[..., o0 + 5 : o0 + 6]
    north = torch.zeros_like(rel_a)
    north[..., 0] = 1.0
    ref = torch.where(has_a > 0, rel_a, torch.where(has_o > 0, rel_o, north))
    n = ref.norm(dim=-1, keepdim=True)
    return torch.where(n > 1e-9, ref / n.clamp_min(1e-9), north)


def encode_action(
    dist_m: torch.Tensor, fwd: torch.Tensor, lat: torch.Tensor, max_step_m: float, dead_zone: float = 0.05
) -> torch.Tensor:
    """The inverse of :func:`action_to_command`'s distance decoding: the egocentric action that runs
    ``dist_m`` (clipped to one slot's ``max_step_m``; 0 = hold) along the unit ``(fwd, lat)`` of the reference
    frame. ``[...], [...], [...] -> [..., 2]``."""
    frac = (dist_m / max_step_m).clamp(0.0, 1.0)
    norm = torch.where(frac > 0, dead_zone + (1.0 - dead_zone) * frac, torch.zeros_like(frac))
    return torch.stack([fwd * norm, lat * norm], dim=-1)


def action_to_command(
    action: torch.Tensor,
    usv_pos_m: torch.Tensor,
    max_step_m: float,
    dt_s: float,
    area_m: float,
    dead_zone: float = 0.05,
    ref_unit: torch.Tensor | None = None,
) -> tuple[torch.Tensor, torch.Tensor]:
    """Eq. (31): an action ``a = (a_f, a_l)`` in [-1, 1]^2 gives the direction phi = bearing(ref) +
    atan2(a_l, a_f) and the distance d = clip((|a| - dead_zone) / (1 - dead_zone), 0, 1) * ``max_step_m``.
    ``[B,N,2] -> target [B,N,2], speed [B,N]``.

    The direction is egocentric: measured from ``ref_unit`` (:func:`reference_unit`; north when None), so
    "steam at the UAV in focus" is one constant action; the Cartesian encoding has no wrap at +-pi, and the
    small dead zone lets a tanh actor hold still (Eq. (33) rewards a motionless USV while it charges).
    """
    norm = action.norm(dim=-1)
    dist = ((norm - dead_zone) / (1.0 - dead_zone)).clamp(0.0, 1.0) * max_step_m
    unit = action / norm.clamp_min(1e-6)[..., None]  # (forward, left) in the reference frame
    if ref_unit is not None:
        fwd, lat = unit[..., 0:1], unit[..., 1:2]
        perp = torch.stack([-ref_unit[..., 1], ref_unit[..., 0]], dim=-1)
        unit = fwd * ref_unit + lat * perp
    target = (usv_pos_m + unit * dist[..., None]).clamp(0.0, area_m)
    return target, dist / dt_s
