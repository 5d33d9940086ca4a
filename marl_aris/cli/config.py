"""``marl-aris config CONFIG|RUN_DIR|CHECKPOINT [--set KEY=VALUE ...]``: print the resolved config.

Every key, in schema order, as YAML: the file's ``extends`` chain resolved (each file lists only
what differs from the one it extends), the ``--set`` overrides applied and the result checked, as
``train``, ``evaluate`` and the other commands would run it. The output loads back as a config
(``marl-aris config configs/hex8_uav3.yaml > my.yaml``)."""

from __future__ import annotations

import argparse

from marl_aris.cli.common import add_set_argument, resolve_source
from marl_aris.config import config_to_yaml


def register(sub) -> None:
    p = sub.add_parser(
        "config", help="print the resolved config (extends chain, --set applied)", description=__doc__
    )
    p.add_argument(
        "source",
        metavar="CONFIG|RUN_DIR|CHECKPOINT",
        help="a config .yaml, a run folder (its config.yaml) or a checkpoint",
    )
    add_set_argument(p)
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    print(config_to_yaml(resolve_source(args.source, args.overrides).config), end="")
    return 0
