"""``seasar train maddpg-search``: train the MADDPG search baseline of Fig. 3 on the ACS env."""

from __future__ import annotations

import argparse

NAME = "maddpg-search"
GROUP = "train"
HELP = "train the MADDPG multi-UAV search baseline"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    from seasar.cli._train_search import add_arguments as common

    common(parser, "autonomy/policies/maddpg_search.pt")


def run(args: argparse.Namespace) -> int:
    from seasar.cli._train_search import run_training

    return run_training("maddpg", args)
