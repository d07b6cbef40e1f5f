"""A search that plans its charging: greedy on the POC, and a receding-horizon choice of when to go charge.

The search is :class:`~seasar.autonomy.search.greedy_ig.GreedyIGPolicy`'s SAR case (headings by POS gained
along rays). On top of it, at each decision the policy scores the plans "search ``k`` more legs, then fly to
deck ``j``, wait for its pad, land, charge and search again from there" and keeps the one that gathers the
most POS per unit time over a horizon of ``HORIZON_S``: what the plan gathers before it reaches the deck,
then the long-run rate of batteries searched from that deck for the rest of the horizon:

* ``k`` runs over 0, 1, 2, 4, 8 legs and the last leg the battery allows before that deck's request
  threshold (``ChargeView.decks_floor_wh``: E_th + the cruise to it + a landing + the margin); a plan past
  it is not considered, and the agent's own threshold request stays the hard floor;
* the gain of a leg here is greedy_ig's best heading score (the POS per leg along its best ray, the best of
  its horizons of 1 to 8 legs); the ``k`` legs may instead fly to the deck's area first and search there
  (the better of the two counts), so a full battery never lands just to reach a richer spot;
* the time of a plan: the legs, the cruise to the deck, what is left of its pad's wait on arrival (the
  occupant's charge and one session per UAV queued for it), a landing, the charge to the target and the
  climb back;
* the long-run rate from a deck: its rays' best POS per leg, over a battery's search (threshold to target)
  and that battery's charge and turnaround: a deck inside the cloud is worth more.

When the best plan starts within ``lead_legs`` legs and the battery allows at most ``early_legs`` more legs
before the agent's own request threshold, the policy asks the agent to open its charging request now (``charge_now``), and while it is that low (the
chosen deck's battery allows at most ``steer_legs`` more legs) it searches on the way: only headings that do
not take it away from the chosen deck. Without a ``ChargeView`` (the training envs, a static case) it is
greedy_ig.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import torch

from seasar.autonomy.search.base import ChargeView, SearchObs
from seasar.autonomy.search.greedy_ig import GreedyIGPolicy, poc_ray_cum, ray_scores

LEGS = (0, 1, 2, 4, 8)  # candidate legs before the deck (and the last the battery allows)
HORIZON_S = 3600.0  # the plans' horizon (docs/assumptions.md, "A search that plans its charging")


@dataclass(frozen=True)
class Plan:
    """The best plan of one UAV: legs before the deck, the deck's slot, the rate [POS/s], the legs the
    battery allows before that deck's threshold."""

    legs: int
    deck: int
    rate: float
    legs_left: int


def plan_rate(
    gain: float,
    fly_s: float,
    deck_rate_per_leg: float,
    wait_s: float,
    energy_wh: float,
    floor_wh: float,
    cv: ChargeView,
    step_s: float,
    horizon_s: float = HORIZON_S,
) -> float:
    """POS per second over ``horizon_s`` of "fly ``fly_s`` (searching for ``gain``) to a deck whose pad is free
    in ``wait_s``, land, charge, climb, and search from there on" at the long-run rate of a battery searched
    from that deck (``deck_rate_per_leg`` a leg, with its own charge and turnaround)."""
    p = cv.p_cruise_w
    wait = max(0.0, wait_s - fly_s)
    arrive_wh = energy_wh - p * fly_s / 3600.0 - cv.e_land_wh
    charge_s = max(0.0, cv.charge_to_wh - arrive_wh) / cv.p_charge_w * 3600.0
    t = fly_s + wait + cv.turnaround_s + charge_s
    full_s = max(0.0, cv.charge_to_wh - floor_wh) / p * 3600.0  # a battery's search, threshold to target
    cycle_s = full_s * (1.0 + p / cv.p_charge_w) + cv.turnaround_s  # ... with its charge and turnaround
    rho = deck_rate_per_leg / step_s * full_s / cycle_s if cycle_s > 0 else 0.0
    return (gain + rho * (horizon_s - t)) / horizon_s


class ChargePlanningPolicy(GreedyIGPolicy):
    """See the module docstring. ``lead_legs``: how early (in legs) the request goes out before the planned
    departure; ``early_legs``: the most legs a battery may have left to the agent's own threshold when it
    asks (a charge taken earlier is one more landing and climb for little energy); ``steer_legs``: how low
    (legs left) the search keeps to headings towards the deck."""

    plans_charging = True  # the agent fills obs.charging and asks charge_now after act

    def __init__(
        self, min_gain_bits: float = 1.5, lead_legs: int = 0, steer_legs: int = 8, early_legs: int = 2
    ) -> None:
        super().__init__(min_gain_bits)
        self.lead_legs = lead_legs
        self.early_legs = early_legs
        self.steer_legs = steer_legs
        self.go = torch.zeros(0, dtype=torch.bool)
        self.plans: list[Plan | None] = []

    def reset(self, obs: SearchObs) -> None:
        super().reset(obs)
        self.go = torch.zeros(obs.pos_m.shape[:2], dtype=torch.bool)
        self.plans = [None] * obs.pos_m.shape[0] * obs.pos_m.shape[1]

    def charge_now(self, obs: SearchObs) -> torch.Tensor:
        """[E, M] bool: open the charging request now (by the plan made at the last ``act``)."""
        return self.go

    def act(self, obs: SearchObs) -> torch.Tensor:
        cv = obs.charging
        if obs.poc is None or cv is None or not bool(cv.decks_valid.any()):
            self.go = torch.zeros(obs.pos_m.shape[:2], dtype=torch.bool)
            return super().act(obs)
        g = obs.grid
        e, m = obs.pos_m.shape[:2]
        b = e * m
        pos = obs.pos_m.reshape(b, 2)
        score = ray_scores(poc_ray_cum(obs, pos), obs)  # [B, A] POS per leg by heading
        decks = cv.decks_pos_m.reshape(b, -1, 2)
        deck_rate = torch.stack(
            [ray_scores(poc_ray_cum(obs, decks[:, j]), obs).amax(-1) for j in range(decks.shape[1])], -1
        )  # [B, D] POS per leg searched from each deck
        here = score.amax(-1)  # [B] POS per leg searched from here
        plans = [
            self._plan(i, cv, pos[i], float(here[i]), deck_rate[i], g.step_s, g.step_m) for i in range(b)
        ]
        self.plans = plans
        leg_wh = cv.p_cruise_w * g.step_s / 3600.0
        above = ((cv.energy_wh - cv.floor_wh) / leg_wh).reshape(b)  # legs left to the agent's own threshold
        self.go = torch.tensor(
            [p is not None and p.legs <= self.lead_legs and float(above[i]) <= self.early_legs
             for i, p in enumerate(plans)],
            dtype=torch.bool,
        ).reshape(e, m)  # fmt: skip
        heads = g.headings().to(pos)
        score = score + 1e-9 * (torch.arange(heads.shape[0])[None, :] == self.prev.reshape(-1, 1)).float()
        sar = obs.sar
        fallback = (sar.datum_m[:, None, :].expand(e, m, 2).reshape(b, 2).to(pos) if sar else pos).clone()
        for i, p in enumerate(plans):
            if p is None or p.legs_left > self.steer_legs:
                continue
            to = decks[i, p.deck] - pos[i]
            away = (heads @ to) < 0  # headings that open the distance to the deck
            score[i] = torch.where(away, score[i] - 1.0, score[i])
            fallback[i] = decks[i, p.deck]
        best = score.argmax(-1)
        wp = pos + g.step_m * heads[best]
        wp = torch.where((score.amax(-1) > 1e-7)[:, None], wp, fallback)
        self.prev = best.reshape(e, m)
        return wp.reshape(e, m, 2)

    def _plan(
        self,
        i: int,
        cv: ChargeView,
        pos: torch.Tensor,
        here: float,
        deck_rate: torch.Tensor,
        step_s: float,
        step_m: float,
    ) -> Plan | None:
        """The best plan of slot ``i`` (its batch index), None without a deck to go to."""
        ei, mi = divmod(i, cv.energy_wh.shape[1])
        energy = float(cv.energy_wh[ei, mi])
        leg_wh = cv.p_cruise_w * step_s / 3600.0
        best: Plan | None = None
        for j in range(cv.decks_valid.shape[-1]):
            if not bool(cv.decks_valid[ei, mi, j]):
                continue
            floor = float(cv.decks_floor_wh[ei, mi, j])
            left = max(0, int(math.floor((energy - floor) / leg_wh)))
            dist = float((cv.decks_pos_m[ei, mi, j] - pos).norm())
            wait = float(cv.decks_free_s[ei, mi, j])
            wait += int(cv.decks_queue[ei, mi, j]) * (cv.turnaround_s + _full_charge_s(cv, floor))
            rich = float(deck_rate[j])
            to_deck_legs = dist / step_m
            for k in sorted({x for x in LEGS if x <= left} | {left}):
                # k legs here then the cruise to the deck, or the cruise first and the legs by the deck
                stay = (k * here, k * step_s + dist / cv.speed_m_s)
                go_first = (max(0.0, k - to_deck_legs) * rich, max(k * step_s, dist / cv.speed_m_s))
                for gain, fly_s in (stay, go_first):
                    r = plan_rate(gain, fly_s, rich, wait, energy, floor, cv, step_s)
                    if best is None or r > best.rate:
                        best = Plan(k, j, r, left)
        return best


def _full_charge_s(cv: ChargeView, floor_wh: float) -> float:
    """A session's charge from about the request threshold to the target level [s]."""
    return max(0.0, cv.charge_to_wh - floor_wh) / cv.p_charge_w * 3600.0
