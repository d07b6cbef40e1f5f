"""Onboard agents: one node per vehicle, talking to its own vehicle over MAVLink and to the fleet over Zenoh.

- :mod:`.node`: the runtime and the lockstep protocol shared by every agent;
- :mod:`.uav`: the UAV brain (map, fusion, search policy, charging cycle);
- :mod:`.usv`: the USV brain (fused map, second-phase route planning, target confirmation, charging service);
- :mod:`.launch`: building agents for a scenario and running them, one per process or all in one.

Policies are chosen by name from their family's registry: ``search`` (:data:`seasar.autonomy.search.POLICIES`),
``planner`` (:data:`seasar.autonomy.plan.PLANNERS`), ``scheduler`` (:data:`seasar.autonomy.charging.SCHEDULERS`).
"""
