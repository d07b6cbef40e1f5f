"""``seasar agent``: run onboard agents (one vehicle, or several in one process) against a running fleet."""

from __future__ import annotations

import argparse

NAME = "agent"
HELP = "run onboard agents for vehicles of a running SITL fleet"


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--scenario", default="paper", help="scenario name or TOML file (as given to seasar sitl)")
    p.add_argument("--uavs", type=int, help="fleet size override (as given to seasar sitl)")
    p.add_argument("--usvs", type=int, help="fleet size override (as given to seasar sitl)")
    p.add_argument("--seed", type=int, help="seed override (as given to seasar sitl)")
    p.add_argument("--vehicle", action="append", required=True, metavar="KIND/SYSID=ADDRESS",
                   help="a vehicle to run an agent for, e.g. uav/1=udpout:127.0.0.1:14600; repeatable")  # fmt: skip
    p.add_argument("--hub", required=True, help="Zenoh endpoint of the run's hub, e.g. tcp/127.0.0.1:7447")
    p.add_argument("--search", default="partitioned", help="UAV search policy")
    p.add_argument("--planner", default="greedy", help="USV route planner")
    p.add_argument("--scheduler", default="assign", help="USV charging scheduler")
    p.add_argument("--paced", action="store_true", help="follow telemetry time instead of lockstep")


def run(args: argparse.Namespace) -> int:
    import dataclasses

    from autonomy.agents.launch import AgentSpec, Policies, run_agents
    from bridges.cli import UsageError
    from sitl.scenario import load_scenario

    sc = load_scenario(args.scenario).with_fleet(args.uavs, args.usvs)
    if args.seed is not None:
        sc = dataclasses.replace(sc, seed=args.seed)
    specs = []
    for v in args.vehicle:
        try:
            name, addr = v.split("=", 1)
            kind, sid = name.split("/")
            if kind not in ("uav", "usv"):
                raise ValueError
            specs.append(AgentSpec(kind, int(sid), addr))
        except ValueError:
            raise UsageError(
                f"--vehicle {v!r}: expected KIND/SYSID=ADDRESS, e.g. uav/1=udpout:127.0.0.1:14600"
            ) from None
    from bridges.cli.sitl import check_learned_scheduler

    check_learned_scheduler(args.scheduler)
    return run_agents(
        sc, specs, args.hub, Policies(args.search, args.planner, args.scheduler), not args.paced
    )
