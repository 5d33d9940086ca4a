"""Step the PettingZoo ParallelEnv with random agents, at the paper's size and at a scale-out size.

Per-entity mode: a ``power_<i>`` agent per clustered BS (its lambda) and a ``uav_<m>`` agent per
ARIS (a move and K phases), every agent with the team reward of paper eq. 12. Prints the agents,
their spaces, and per episode the return, the mean sum rate and the QoS violations from the
infos.

Usage::

    python examples/pettingzoo_random.py [--episodes 2] [--slots 250]
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

import marl_aris

PAPER = Path(__file__).resolve().parents[1] / "configs" / "paper.yaml"


def run(overrides: dict, episodes: int, seed: int) -> None:
    env = marl_aris.parallel_env(PAPER, {"agents.mode": "per_entity", **overrides})
    print(f"{env.metadata['name']} with {overrides or 'the paper config'}")
    for agent in env.possible_agents[:2] + env.possible_agents[-1:]:
        print(f"  {agent:9s} obs {env.observation_space(agent).shape}  action {env.action_space(agent)}")
    print(f"  ... {len(env.possible_agents)} agents, state {env.state_space.shape}")
    for a in env.possible_agents:
        env.action_space(a).seed(seed)
    for ep in range(episodes):
        env.reset(seed=seed + ep)
        ret, sum_rates, violations = 0.0, [], 0
        while env.agents:
            actions = {a: env.action_space(a).sample() for a in env.agents}
            _, rewards, _, _, infos = env.step(actions)
            info = infos[env.possible_agents[0]]
            ret += rewards[env.possible_agents[0]]
            sum_rates.append(info["sum_rate"])
            violations += sum(info["qos_violation"].values())
        print(
            f"  episode {ep}: return {ret:.1f}, mean sum rate {np.mean(sum_rates):.3f} bps/Hz, "
            f"{violations} QoS violations over {len(sum_rates)} slots"
        )
    env.close()


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--episodes", type=int, default=2)
    ap.add_argument("--slots", type=int, default=250, help="slots per episode (scenario.slots)")
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args()
    run({"scenario.slots": args.slots}, args.episodes, args.seed)
    run(
        {
            "scenario.slots": args.slots,
            "scenario.layout": "hex",
            "scenario.num_cells": 8,
            "scenario.num_uavs": 3,
            "scenario.num_obstacles": 12,
        },
        args.episodes,
        args.seed,
    )


if __name__ == "__main__":
    main()
