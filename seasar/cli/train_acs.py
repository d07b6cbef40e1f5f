"""``seasar train acs``: train the ACS search policy with MAAC (Section 4.2.1, Algorithm 1)."""

from __future__ import annotations

import argparse

NAME = "acs"
GROUP = "train"
HELP = "train the ACS multi-UAV search policy with MAAC (attention critic)"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    from seasar.cli._train_search import add_arguments as common

    common(parser, "autonomy/policies/acs.pt")


def run(args: argparse.Namespace) -> int:
    from seasar.cli._train_search import run_training

    return run_training("acs", args)
