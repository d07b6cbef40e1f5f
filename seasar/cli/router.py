"""``seasar router``: a Zenoh router for fleets spread over several machines.

Runs one session in router mode (the built config: multicast scouting off) listening on the given
endpoints, prints ``seasar router: listening on <endpoint>`` per endpoint (flushed, so a parent process can
wait for it), and runs until SIGINT or SIGTERM, then closes the session and exits 0. Agents on other
machines reach it with ``--zenoh-connect tcp/<this host>:7447`` or the scenario's ``[zenoh] connect`` list.
"""

from __future__ import annotations

import argparse

NAME = "router"
HELP = "Run a Zenoh router (for fleets spread over several machines)"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    from seasar.bridges.zenoh.config import DEFAULT_ROUTER_ENDPOINT
    from seasar.cli.args import zenoh_endpoint

    parser.add_argument(
        "--listen",
        action="append",
        type=zenoh_endpoint,
        default=[],
        metavar="ENDPOINT",
        help=f"endpoint to listen on (default {DEFAULT_ROUTER_ENDPOINT}; tcp/0.0.0.0:7447 for every "
        "interface); repeatable",
    )
    parser.add_argument(
        "--connect",
        action="append",
        type=zenoh_endpoint,
        default=[],
        metavar="ENDPOINT",
        help="another router to connect to; repeatable",
    )


def run(args: argparse.Namespace) -> int:
    import signal
    import threading

    from seasar.bridges.zenoh.config import EndpointError, ZenohSettings, open_session
    from seasar.cli.args import UsageError

    try:
        settings = ZenohSettings("router", tuple(args.connect), tuple(args.listen) or None)
    except EndpointError as e:
        raise UsageError(str(e)) from None

    stop = threading.Event()
    previous = {s: signal.signal(s, lambda *_: stop.set()) for s in (signal.SIGINT, signal.SIGTERM)}
    try:
        try:
            session_cm = open_session(settings)
            session = session_cm.__enter__()
        except Exception as e:  # zenoh.ZError: address in use, unreachable interface, ...
            raise UsageError(
                f"cannot start the router on {', '.join(settings.listen_endpoints)}: {e}"
            ) from None
        try:
            for ep in settings.listen_endpoints:
                print(f"seasar router: listening on {ep}", flush=True)
            print(f"seasar router: zid {session.zid()}; Ctrl-C or SIGTERM stops it", flush=True)
            while not stop.wait(0.2):
                pass
        finally:
            session_cm.__exit__(None, None, None)
        print("seasar router: stopped", flush=True)
        return 0
    finally:
        for s, h in previous.items():
            signal.signal(s, h)
