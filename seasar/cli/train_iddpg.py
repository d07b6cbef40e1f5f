"""``seasar train iddpg``: train the IDDPG baseline (independent critics) on the charging env."""

from __future__ import annotations

import argparse

from seasar.cli.train_scs import add_arguments as _add_arguments
from seasar.cli.train_scs import run_algo

NAME = "iddpg"
GROUP = "train"
HELP = "Train the IDDPG charging baseline (independent DDPG learners) on the batched charging env"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    _add_arguments(parser)


def run(args: argparse.Namespace) -> int:
    return run_algo(args, "iddpg")
