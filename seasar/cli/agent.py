"""``seasar agent``: run onboard agents (one vehicle, or several in one process) against a running fleet."""

from __future__ import annotations

import argparse

NAME = "agent"
HELP = "run onboard agents for vehicles of a running SITL fleet"


def add_arguments(p: argparse.ArgumentParser) -> None:
    from seasar.cli import nonneg_int, zenoh_endpoint
    from seasar.cli.sitl import add_policy_arguments

    p.add_argument("--scenario", default="paper", help="scenario name or TOML file (as given to seasar sitl)")
    p.add_argument("--uavs", type=nonneg_int, help="fleet size override (as given to seasar sitl)")
    p.add_argument("--usvs", type=nonneg_int, help="fleet size override (as given to seasar sitl)")
    p.add_argument("--seed", type=nonneg_int, help="seed override (as given to seasar sitl)")
    p.add_argument("--vehicle", action="append", required=True, metavar="KIND/SYSID=ADDRESS",
                   help="a vehicle to run an agent for, e.g. uav/1=udpout:127.0.0.1:14600; repeatable")  # fmt: skip
    p.add_argument("--hub", required=True, type=zenoh_endpoint,
                   help="Zenoh endpoint of the run's hub, e.g. tcp/127.0.0.1:7447")  # fmt: skip
    add_policy_arguments(p)
    p.add_argument("--paced", action="store_true", help="follow telemetry time instead of lockstep")


def parse_vehicle(text: str) -> tuple[str, int, str]:
    """``KIND/SYSID=ADDRESS`` -> ``(kind, sysid, address)``; the address is a UDP MAVLink address
    (:func:`bridges.mavlink.parse_connection`, which checks the port). Raises ``UsageError``."""
    from seasar.bridges.mavlink import parse_connection
    from seasar.cli import UsageError

    try:
        name, addr = text.split("=", 1)
        kind, sid = name.split("/")
        if kind not in ("uav", "usv"):
            raise ValueError
        sysid = int(sid)
    except ValueError:
        raise UsageError(
            f"--vehicle {text!r}: expected KIND/SYSID=ADDRESS, e.g. uav/1=udpout:127.0.0.1:14600"
        ) from None
    try:
        parse_connection(addr)
    except ValueError as e:
        raise UsageError(f"--vehicle {text!r}: {e}") from None
    return kind, sysid, addr


def run(args: argparse.Namespace) -> int:
    import dataclasses

    from seasar.autonomy.agents.launch import AgentSpec, Policies, run_agents, sysids
    from seasar.cli import UsageError
    from seasar.cli.sitl import check_learned_scheduler, check_learned_search
    from seasar.sitl.scenario import load_scenario

    sc = load_scenario(args.scenario).with_fleet(args.uavs, args.usvs)
    if args.seed is not None:
        sc = dataclasses.replace(sc, seed=args.seed)
    specs = [AgentSpec(*parse_vehicle(v)) for v in args.vehicle]
    uavs, usvs = sysids(sc)
    for s in specs:
        known = uavs if s.kind == "uav" else usvs
        if s.sysid not in known:
            has = (
                f"its {s.kind.upper()} sysids are {known[0]}-{known[-1]}"
                if known
                else f"it has no {s.kind.upper()}s"
            )
            raise UsageError(f"--vehicle {s.name}: not in the scenario ({has})")
    check_learned_scheduler(args.scheduler)
    check_learned_search(args.search)
    return run_agents(
        sc, specs, args.hub, Policies(args.search, args.planner, args.scheduler), not args.paced
    )
