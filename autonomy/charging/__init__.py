"""Multi-USV charging schedulers (Section 4.3): who serves which UAV, and where each USV goes.

The scheduler interface
-----------------------

One contract serves the batched training env (``autonomy.train.charging_env``) and the onboard USV agents
of the SITL. Every planning slot (the env's step, 90 s by default; an agent may re-plan more often), a
scheduler receives

- ``requests``: open :class:`ChargingRequest` records (``uav_id``, ``pos_m`` local NED (north, east) m,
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

Implementations (``make_scheduler(name)``):

- ``assign``: urgency-weighted Hungarian assignment over deck slots (:mod:`.assign`), the strong classical
  baseline; USVs steam to the intercept point.
- ``auction``: the online auction of the paper's comparison (:mod:`.auction`), highest bidder wins.
- ``scs``: the MADDPG-trained movement policy (:mod:`.scs`) on top of the ``assign`` matching, loaded from
  ``autonomy/policies/scs.pt``; ``iddpg`` the same with the IDDPG policy.
"""

from __future__ import annotations

from seasar.autonomy.charging.base import (
    Assignment,
    ChargingRequest,
    FleetConstants,
    Plan,
    Scheduler,
    UAVStatus,
    USVCommand,
    USVStatus,
)

SCHEDULERS = ("scs", "iddpg", "auction", "assign")


def make_scheduler(name: str, constants: FleetConstants | None = None, **kwargs) -> Scheduler:
    """Build a scheduler by name (one of :data:`SCHEDULERS`); ``kwargs`` go to its constructor."""
    if name == "assign":
        from seasar.autonomy.charging.assign import UrgencyAssignment

        return UrgencyAssignment(constants, **kwargs)
    if name == "auction":
        from seasar.autonomy.charging.auction import OnlineAuction

        return OnlineAuction(constants, **kwargs)
    if name in ("scs", "iddpg"):
        from seasar.autonomy.charging.scs import LearnedScheduler

        return LearnedScheduler.from_policy(name, constants=constants, **kwargs)
    raise ValueError(f"unknown scheduler {name!r} (choose from {', '.join(SCHEDULERS)})")


__all__ = [
    "SCHEDULERS",
    "Assignment",
    "ChargingRequest",
    "FleetConstants",
    "Plan",
    "Scheduler",
    "UAVStatus",
    "USVCommand",
    "USVStatus",
    "make_scheduler",
]
