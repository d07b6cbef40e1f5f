"""``seasar replay RUN.mcap``: open a run log in the Rerun viewer, or ``--save OUT.rrd`` headless.

The viewer is spawned bound to 127.0.0.1 (never all interfaces); ``--connect URL`` sends to a viewer that
is already running instead; ``--screenshot OUT.png`` replays into a headless viewer and saves a picture. A
SAR case's log also gets its POC every ``--poc-every-s`` of simulated time and its POS curve. A crashed
(truncated) log replays up to its last complete chunk, and the command says how much was lost. A file that is not MCAP is one line of error, exit code 2.
"""

from __future__ import annotations

import argparse

NAME = "replay"
HELP = "Replay an MCAP run log in the Rerun viewer (or save it as .rrd)"


def window_size(text: str) -> str:
    """``WIDTHxHEIGHT`` in pixels (both > 0), returned as given (the viewer's ``--window-size``)."""
    w, sep, h = text.partition("x")
    if not (sep and w.isdigit() and h.isdigit() and int(w) > 0 and int(h) > 0):
        raise argparse.ArgumentTypeError(f"expected WIDTHxHEIGHT in pixels, e.g. 1600x1000, got {text!r}")
    return text


def add_arguments(parser: argparse.ArgumentParser) -> None:
    from seasar.cli.args import port, positive_float

    parser.add_argument("log", help="the MCAP run log (logs/<run>.mcap)")
    out = parser.add_mutually_exclusive_group()
    out.add_argument(
        "--save", metavar="OUT.rrd", help="write a Rerun recording instead of opening the viewer"
    )
    out.add_argument(
        "--connect",
        metavar="URL",
        help="send to a running viewer (e.g. rerun+http://127.0.0.1:9876/proxy) instead of spawning one",
    )
    out.add_argument(
        "--screenshot",
        metavar="OUT.png",
        help="replay into a headless viewer (Vulkan: a GPU or Mesa lavapipe) and save a screenshot",
    )
    parser.add_argument(
        "--port", type=port, default=None, help="port of the spawned viewer (default: a free one)"
    )
    parser.add_argument(
        "--window-size", type=window_size, default="1600x1000", help="screenshot size (default 1600x1000)"
    )
    parser.add_argument(
        "--poc-every-s",
        type=positive_float,
        default=60.0,
        metavar="S",
        help="a SAR case's POC frame every S seconds of simulated time (default 60: 720 frames for 12 h)",
    )


def run(args: argparse.Namespace) -> int:
    from seasar.analysis.replay import replay, screenshot
    from seasar.bridges.mcap_io import LogError
    from seasar.bridges.rerun_io import ViewerError, start_viewer
    from seasar.cli.args import UsageError, check_output_path

    if args.save is not None and not str(args.save).endswith(".rrd"):
        raise UsageError(f"--save expects a .rrd path, got {args.save!r}")
    for flag, out in (("--save", args.save), ("--screenshot", args.screenshot)):
        if out is not None:
            check_output_path(out, flag)  # both writers create missing folders
    try:
        from seasar.bridges.mcap_io import LogReader

        LogReader(args.log)  # fail on a bad file before a viewer is spawned
        if args.screenshot:
            result = screenshot(
                args.log, args.screenshot, window_size=args.window_size, poc_period_s=args.poc_every_s
            )
            print(f"seasar replay: screenshot {result.output} ({result.report.describe()})")
            return 0
        url = args.connect
        if args.save is None and url is None:
            url = start_viewer(args.port)
            print(f"seasar replay: viewer on {url}", flush=True)
        result = replay(
            args.log,
            save=args.save,
            connect_url=None if args.save else url,
            keep_existing=True,
            poc_period_s=args.poc_every_s,
        )
    except LogError as e:
        raise UsageError(str(e)) from None
    except ViewerError as e:
        if args.screenshot:  # the log is unchanged and nothing was written (an older OUT.png is kept)
            raise UsageError(f"--screenshot: {e}") from None
        raise UsageError(f"{e}; use --save OUT.rrd to replay without a display") from None
    except OSError as e:
        raise UsageError(f"cannot write {args.save or args.screenshot}: {e.strerror or e}") from None
    print(f"seasar replay: {result.describe()}")
    if "poc_frames" in result.extra:
        sar = result.extra["sar"]
        print(
            f"seasar replay: SAR case: {result.extra['poc_frames']} POC frames (every {args.poc_every_s:g} s), "
            f"POS {100 * sar.pos_at(sar.end_s):.1f} % at the end"
        )
    print(f"seasar replay: {result.report.describe()}")
    return 0
