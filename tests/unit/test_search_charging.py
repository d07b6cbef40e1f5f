"""The search that plans its charging (``greedy_charge``, autonomy/search/charge_plan.py): the rate of a plan
against a hand-worked case, the plan choice on tiny POC grids, and greedy_ig's behaviour without a
ChargeView."""

from __future__ import annotations

import math

import pytest
import torch

from seasar.autonomy.search import ChargeView, SearchGrid, SearchObs, make_policy
from seasar.autonomy.search.charge_plan import plan_rate

GRID = SearchGrid(
    size_m=10000.0, cell_m=100.0, n_cells=100, half_cells=1, step_m=500.0, step_s=45.0, r_cm_m=3000.0,
    detect_p=0.9, false_p=0.1, episode_steps=300,
)  # fmt: skip
P_CRUISE_W, SPEED_M_S, E_TH_WH, E_LAND_WH, MARGIN_WH = 123.0, 11.0, 19.5, 4.8, 12.0
LEG_WH = P_CRUISE_W * GRID.step_s / 3600.0  # 1.5375 Wh a leg


def _floor(dist_m: float) -> float:
    """The request threshold to one free deck, by hand: E_th + the cruise to it + a landing + the margin."""
    return E_TH_WH + P_CRUISE_W * dist_m / SPEED_M_S / 3600.0 + E_LAND_WH + MARGIN_WH


def _obs(poc: torch.Tensor, pos: list[tuple[float, float]], energy: list[float], deck=(5000.0, 5000.0)):
    """One environment, ``len(pos)`` UAVs (not hearing each other), one free deck at ``deck``."""
    m = len(pos)
    d = [math.dist(p, deck) for p in pos]
    cv = ChargeView(
        energy_wh=torch.tensor([energy]),
        floor_wh=torch.tensor([[_floor(x) for x in d]]),
        decks_pos_m=torch.tensor([deck]).expand(1, m, 1, 2).clone(),
        decks_floor_wh=torch.tensor([[[_floor(x)] for x in d]]),
        decks_free_s=torch.zeros(1, m, 1),
        decks_queue=torch.zeros(1, m, 1, dtype=torch.long),
        decks_valid=torch.ones(1, m, 1, dtype=torch.bool),
        p_cruise_w=P_CRUISE_W, p_charge_w=184.0, speed_m_s=SPEED_M_S, charge_to_wh=87.8, e_land_wh=E_LAND_WH,
        turnaround_s=150.0,
    )  # fmt: skip
    n = GRID.n_cells
    return SearchObs(
        pos_m=torch.tensor([pos]),
        n_pos=torch.zeros(1, m, n, n, dtype=torch.int32),
        n_neg=torch.zeros(1, m, n, n, dtype=torch.int32),
        peers_pos_m=torch.zeros(1, m, 1, 2),
        peers_valid=torch.zeros(1, m, 1, dtype=torch.bool),
        energy_used_wh=torch.zeros(1, m),
        uav_index=torch.arange(m)[None],
        fleet_size=m,
        step=0,
        grid=GRID,
        poc=poc.expand(1, m, n, n).clone(),
        charging=cv,
    )


def _go(obs: SearchObs) -> list[bool]:
    pol = make_policy("greedy_charge")
    pol.reset(obs)
    pol.act(obs)
    return [bool(x) for x in pol.charge_now(obs)[0]]


def test_the_rate_of_a_plan_is_the_hand_worked_one() -> None:
    cv = ChargeView(
        energy_wh=torch.zeros(1, 1), floor_wh=torch.zeros(1, 1), decks_pos_m=torch.zeros(1, 1, 1, 2),
        decks_floor_wh=torch.zeros(1, 1, 1), decks_free_s=torch.zeros(1, 1, 1),
        decks_queue=torch.zeros(1, 1, 1, dtype=torch.long), decks_valid=torch.ones(1, 1, 1, dtype=torch.bool),
        p_cruise_w=100.0, p_charge_w=200.0, speed_m_s=10.0, charge_to_wh=90.0, e_land_wh=5.0, turnaround_s=100.0,
    )  # fmt: skip
    # 2 legs of 50 s + 1000 m at 10 m/s = 200 s flown, 5.556 Wh; lands at 40 - 5.556 - 5 = 29.444 Wh and
    # charges 60.556 Wh at 200 W = 1090 s: at the deck's rate from 200 + 100 + 1090 = 1390 s on. A battery
    # from there searches (90 - 30) Wh at 100 W = 2160 s = 43.2 legs of 0.002 = 0.0864 in 2160 x 1.5 + 100 s.
    r = plan_rate(0.01, 200.0, 0.002, 0.0, 40.0, 30.0, cv, 50.0, horizon_s=3600.0)
    assert r == pytest.approx((0.01 + 0.0864 / 3340.0 * (3600.0 - 1390.0)) / 3600.0, rel=1e-6)
    # a pad busy for 500 s: 300 s of it left on arrival
    r_wait = plan_rate(0.01, 200.0, 0.002, 500.0, 40.0, 30.0, cv, 50.0, horizon_s=3600.0)
    assert r_wait == pytest.approx((0.01 + 0.0864 / 3340.0 * (3600.0 - 1690.0)) / 3600.0, rel=1e-6)


def test_a_uav_far_from_the_deck_heads_for_it_at_a_higher_energy_than_one_beside_it() -> None:
    poc = torch.full((1, 1, GRID.n_cells, GRID.n_cells), 1.0 / GRID.n_cells**2)  # the same search everywhere
    pos = [(5000.0, 5100.0), (5000.0, 6900.0)]  # 100 m and 1900 m from the deck
    first = [None, None]  # the highest energy at which each asks for its charge
    for tenth in range(600, 300, -1):
        e = tenth / 10.0
        for i, go in enumerate(_go(_obs(poc, pos, [e, e]))):
            if go and first[i] is None:
                first[i] = e
    near, far = first
    assert near is not None and far is not None
    # the thresholds differ by the cruise over the 1800 m between them (5.59 Wh): the far UAV asks that much
    # earlier, give or take a leg
    gap = _floor(1900.0) - _floor(100.0)
    assert gap == pytest.approx(5.59, abs=0.01)
    assert far - near == pytest.approx(gap, abs=LEG_WH + 0.1)
    # and neither asks later than one leg before its own threshold (the plan asks one leg ahead)
    assert near >= _floor(100.0) and far >= _floor(1900.0)
    assert near <= _floor(100.0) + 2 * LEG_WH + 0.1 and far <= _floor(1900.0) + 2 * LEG_WH + 0.1


def test_low_on_a_searched_out_spot_it_goes_now_but_not_where_the_survivors_may_be() -> None:
    n = GRID.n_cells
    e = _floor(3000.0) + 1.5 * LEG_WH  # one leg left before the threshold
    pos = [(2000.0, 5000.0)]  # 3000 m south of the deck
    by_deck = torch.zeros(1, 1, n, n)
    by_deck[..., 48:53, 48:53] = 0.04  # all the mass about the deck: nothing within 2.5 km of the UAV
    assert _go(_obs(by_deck, pos, [e])) == [True]
    here = torch.zeros(1, 1, n, n)
    here[..., 15:25, 45:55] = 0.01  # all the mass about the UAV (none within 2.5 km of the deck)
    assert _go(_obs(here, pos, [e])) == [False]
    # with a full battery it goes on searching even where nothing is left here
    assert _go(_obs(by_deck, pos, [85.0])) == [False]


def test_low_it_searches_on_the_way_to_the_deck() -> None:
    n = GRID.n_cells
    poc = torch.zeros(1, 1, n, n)
    poc[..., 0:25, 40:60] = 0.0025  # mass to the south, the deck to the north
    pos = [(3500.0, 5000.0)]
    pol = make_policy("greedy_charge")
    full = _obs(poc, pos, [85.0])
    pol.reset(full)
    assert float(pol.act(full)[0, 0, 0]) < 3500.0  # a full battery: south, to the mass
    low = _obs(poc, pos, [_floor(1500.0) + 3.5 * LEG_WH])  # three legs left
    wp = pol.act(low)[0, 0]
    assert math.dist(wp.tolist(), (5000.0, 5000.0)) <= 1500.0 + 1e-3  # not away from the deck


def test_without_a_charge_view_it_flies_as_greedy_ig_and_never_asks() -> None:
    n = GRID.n_cells
    g = torch.Generator().manual_seed(3)
    poc = torch.rand(1, 1, n, n, generator=g)
    poc = poc / poc.sum()
    obs = _obs(poc, [(1200.0, 700.0)], [30.0])
    obs.charging = None
    ours, ref = make_policy("greedy_charge"), make_policy("greedy_ig")
    ours.reset(obs)
    ref.reset(obs)
    for _ in range(3):
        a, b = ours.act(obs), ref.act(obs)
        assert torch.equal(a, b)
        obs.pos_m = a
    assert not bool(ours.charge_now(obs).any())
