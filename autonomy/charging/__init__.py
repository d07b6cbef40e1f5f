"""Multi-USV charging schedulers (Section 4.3): who serves which UAV, and where each USV goes.

The scheduler interface
-----------------------

One contract serves the batched training env (``autonomy.envs.charging_env``) and the onboard USV agents
of the SITL. Every planning slot (the env's step, 90 s by default; an agent may re-plan more often), a
scheduler receives

- ``requests``: open :class:`OpenRequest` records (``uav_id``, ``pos_m`` local NED (north, east) m,
  ``energy_wh`` residual energy, ``urgency`` Eq. (12), ``stamp_s`` time first issued), one per UAV that asked
  for a charge and is not yet on a deck;
- ``usvs``: a :class:`USVStatus` per charging USV (``usv_id``, ``pos_m``, ``deck_free_s`` time until its deck
  is free, ``occupied`` Psi of Eq. (29), ``last_cost_wh`` E_cost of Eq. (7));
- ``now_s``: simulated time; ``uavs``: optional :class:`UAVStatus` telemetry of every UAV (SCS uses it to
  pre-position);

and returns a :class:`Plan`:

- ``assignments``: one :class:`Assignment` (``uav_id``, ``usv_id``, ``rendezvous_m``, ``eta_s``) per request
  it serves; the UAV flies to its USV (towards ``rendezvous_m``, then the USV itself), lands when the deck
  is free, charges and takes off;
- ``commands``: one :class:`USVCommand` (``usv_id``, ``target_m``, ``speed_m_s``) per USV for the slot (a USV
  with a UAV on deck is commanded to hold);
- ``unassigned``: request ids left without a USV (they fly to the nearest USV meanwhile).

``reset()`` clears per-mission memory. Schedulers are pure Python objects: no I/O, no clock.

The request rule shared by UAV agents and the env is :meth:`FleetConstants.request_threshold_wh`
(E_th + cruise energy to the nearest USV + one landing + a margin).

Implementations (:data:`SCHEDULERS`, built with ``make_scheduler(name)``):

- ``assign``: urgency-weighted Hungarian assignment over deck slots (:mod:`.assign`), the strong classical
  baseline; USVs steam to the intercept point.
- ``auction``: the online auction of the paper's comparison (:mod:`.auction`), highest bidder wins.
- ``follow``: ``assign`` plus predicted demand (:mod:`.follow`): USVs committed to UAVs before their
  requests, a charging UAV carried towards its drift station.
- ``scs``: the MADDPG-trained movement policy (:mod:`.scs`) on top of the ``assign`` matching, loaded from
  ``autonomy/policies/scs.pt``; ``iddpg`` the same with the IDDPG policy.
"""

from __future__ import annotations

from typing import Any

from seasar.autonomy.charging.base import (
    Assignment,
    FleetConstants,
    OpenRequest,
    Plan,
    Scheduler,
    UAVStatus,
    USVCommand,
    USVStatus,
)
from seasar.autonomy.registry import Entry, Registry, missing_methods

_HERE = "seasar.autonomy.charging"

SCHEDULERS = Registry(
    "scheduler",
    options=("constants", "path"),
    default="assign",  # what --scheduler flies when not given
    sar_default="follow",  # ... on a SAR case: the best measured there (docs/results/endurance.md)
    group="seasar.scheduler",  # plugins' entry points (docs/plugins.md)
    check=lambda built: missing_methods(built, "reset", "plan"),
    probe=lambda: ((), {"constants": None}),
    entries=(
        Entry("assign", f"{_HERE}.assign:UrgencyAssignment", "urgency-weighted assignment of requests to decks"),
        Entry("auction", f"{_HERE}.auction:OnlineAuction", "the online auction, highest bidder wins"),
        Entry("scs", f"{_HERE}.scs:load_scs", "SCS, the MADDPG actor (autonomy/policies/scs.pt)", learned=True),
        Entry("iddpg", f"{_HERE}.scs:load_iddpg", "the IDDPG actor (autonomy/policies/iddpg.pt)", learned=True),
        Entry("follow", f"{_HERE}.follow:FollowScheduler", "assign plus predicted demand, chargers following the drift"),
    ),
)  # fmt: skip
"""The charging schedulers by name. Options: ``constants`` (:class:`FleetConstants`, default the paper's
fleet), ``path`` (a learned scheduler's weights file instead of the shipped one). Installed plugins (entry
points of the group ``seasar.scheduler``) follow the built-ins."""


def make_scheduler(name: str, constants: FleetConstants | None = None, **options: Any) -> Scheduler:
    """Build the scheduler ``name`` of :data:`SCHEDULERS`; raises ``UnknownName`` (a ``ValueError``)."""
    return SCHEDULERS.build(name, constants=constants, **options)


__all__ = [
    "SCHEDULERS",
    "Assignment",
    "OpenRequest",
    "FleetConstants",
    "Plan",
    "Scheduler",
    "UAVStatus",
    "USVCommand",
    "USVStatus",
    "make_scheduler",
]
