"""What ``reproduce paper`` runs: methods, the figures' sweep points, and the two budgets.

Every method is the paper config (``configs/paper.yaml``) plus overrides: the RL variants are
config switches of the same MO-PPO trainer (docs/baselines.md), ``mo_ppo`` the paper's
algorithm as published and ``mo_ppo_marl_aris`` the package's learner
(:data:`marl_aris.config.learner.LEARNER`, ``configs/default.yaml``); the baselines are policies
of :mod:`baselines`. A *point* is one (P_t, K) pair; Figs. 3 and 4 share the point
(10 dBm, 120) and Fig. 2 runs at the paper point (20 dBm, 120) of its caption.

Choice of the sweep points (measured with ``closed_form`` and ``exhaustive`` on the paper layout):

* P_t (Fig. 3, K = 120): 0 .. 30 dBm in 10 dB steps. The sum rate rises over the whole range
  but saturates above about 20 dBm: the system is interference-limited (the direct inter-cell
  links do not shrink with P_t, and NOMA's edge user hears its own cluster's centre-user signals).
  CoMP-OMA has neither limit on its edge user (full-power JT without intra-cluster
  interference), so it closes on NOMA at high power: with CSI-aware phases OMA reaches 17.1 bps/Hz
  at 40 dBm against NOMA's 17.3. 30 dBm is therefore the top of the figure, where NOMA's advantage
  is still clear; see ``docs/reproduce.md`` for what happens beyond.
* K (Fig. 4, P_t = 10 dBm): doubling from 15 to 240 elements. The sum-rate gain per element is
  small (the best lambda shifts rate from centre user c1 to the edge user as K grows), about
  0.1-0.2 bps/Hz per doubling, so equal steps of K (30, 60, 90, ...) give differences that are
  within the Monte Carlo noise at the top of the range; doubling keeps them apart.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from functools import partial

from marl_aris.config.learner import LEARNER
from marl_aris.policies import Policy
from marl_aris.registry import make_baseline, policy_class

PAPER_TX_POWER_DBM = 20.0
"""P_t of Fig. 2 (its caption) and of Fig. 5 (the paper config)"""
PAPER_RIS_ELEMENTS = 120
"""K of Figs. 2, 3 and 5 (their captions)"""
FIG4_TX_POWER_DBM = 10.0
"""P_t of Fig. 4 (its caption)"""
FIG5_EPISODES = 10
"""evaluation episodes averaged for the trajectory of Fig. 5 (its caption)"""
FIG5_EVERY_SLOTS = 25
"""Fig. 5 shows the position every this many slots (its caption)"""


@dataclass(frozen=True)
class Point:
    """One sweep point: BS transmit power and ARIS size."""

    tx_power_dbm: float
    """P_t per BS in dBm"""
    ris_elements: int
    """K"""

    @property
    def key(self) -> str:
        """Folder name of the point, e.g. ``pt20_k120``."""
        return f"pt{self.tx_power_dbm:g}_k{self.ris_elements}"

    @property
    def overrides(self) -> dict:
        """Config overrides that put a config at this point."""
        return {"channel.tx_power_dbm": self.tx_power_dbm, "scenario.ris_elements": self.ris_elements}


PAPER_POINT = Point(PAPER_TX_POWER_DBM, PAPER_RIS_ELEMENTS)
"""the point of Figs. 2 and 5"""


@dataclass(frozen=True)
class Method:
    """A line (or bar) of the figures.

    Attributes:
        name: the method name of the CSVs (docs/design.md, "At the command line").
        label: its legend label.
        overrides: config switches of an RL variant (``trained``), applied on top of the point.
        policy: for a baseline, ``seed -> Policy``; None for a trained method.
    """

    name: str
    label: str
    overrides: dict | None = None
    policy: Callable[[int], Policy] | None = None

    @property
    def trained(self) -> bool:
        """Whether the method is an MO-PPO run (trained, then evaluated from its checkpoint)."""
        return self.policy is None


METHODS: dict[str, Method] = {
    m.name: m
    for m in [
        Method("mo_ppo", "MO-PPO as published", overrides={}),
        Method("mo_ppo_marl_aris", "MO-PPO (marl_aris)", overrides=dict(LEARNER)),
        Method("mo_ppo_random_ps", "MO-PPO, random PS", overrides={"agents.phase_mode": "random"}),
        Method("h_ppo", "H-PPO (hover)", overrides={"agents.trajectory": "hover"}),
        Method("comp_oma", "CoMP-OMA", overrides={"system.access": "oma"}),
        # baselines from the policy registry (the exhaustive plan of seed s uses Monte Carlo seed s)
        Method("exhaustive", "Exhaustive search", policy=partial(make_baseline, "exhaustive")),
        Method(
            "closed_form", "Closed form (hover)", policy=lambda seed: policy_class("closed_form")(targets=1)
        ),
        Method(
            "closed_form_superposed",
            "Closed form toward the 2 nearest edge users (hover)",
            policy=lambda seed: policy_class("closed_form")(targets=2),
        ),
        Method("los", "LOS co-phasing (hover, no CSI)", policy=lambda seed: policy_class("los")(targets=1)),
        Method(
            "los_edge_users",
            "LOS co-phasing (edge-user path, no CSI)",
            policy=lambda seed: policy_class("los")(path="edge_users", targets=1),
        ),
        Method(
            "los_superposed",
            "LOS co-phasing toward the 2 nearest edge users (hover, no CSI)",
            policy=lambda seed: policy_class("los")(targets=2),
        ),
        Method("no_ris", "No RIS", policy=partial(make_baseline, "no_ris")),
    ]
}
"""every method, by CSV name"""

FIG2_METHODS = ("mo_ppo", "mo_ppo_marl_aris", "mo_ppo_random_ps", "comp_oma")
"""training curves of Fig. 2 (plus the exhaustive level)"""
FIG3_METHODS = ("mo_ppo", "h_ppo", "comp_oma", "exhaustive", "closed_form", "los", "no_ris")
"""lines of Fig. 3"""
FIG4_METHODS = ("mo_ppo", "exhaustive", "closed_form", "no_ris")
"""bars of Fig. 4 (the paper discusses the MO-PPO / exhaustive gap as K grows)"""
PAPER_POINT_METHODS = (*FIG2_METHODS, "los", "exhaustive")
"""rows of the Fig. 2 table: the trained curves, the no-CSI reference and the upper reference"""


@dataclass(frozen=True)
class Budget:
    """How much ``reproduce paper`` runs.

    Baselines run at every point; trained methods at the ``trained_*`` subset (the quick budget
    trains at fewer points to fit its time).
    """

    name: str
    """``full`` or ``quick``"""
    seeds: int
    """seeds per method and point (training seed, exhaustive Monte Carlo seed, evaluation seed)"""
    train_episodes: int
    """training episodes of every MO-PPO run (``train.episodes``)"""
    eval_episodes: int
    """evaluation episodes per method, point and seed"""
    tx_powers_dbm: tuple[float, ...]
    """P_t points of Fig. 3"""
    trained_tx_powers_dbm: tuple[float, ...]
    """the P_t points where the trained methods of Fig. 3 run"""
    ris_elements: tuple[int, ...]
    """K points of Fig. 4"""
    trained_ris_elements: tuple[int, ...]
    """the K points where MO-PPO runs in Fig. 4"""
    exhaustive_grid_m: float
    """``baseline.grid_m`` of exhaustive search (metres)"""
    exhaustive_mc_samples: int
    """``baseline.mc_samples`` of exhaustive search"""

    def fig3_points(self) -> list[Point]:
        return [Point(p, PAPER_RIS_ELEMENTS) for p in self.tx_powers_dbm]

    def fig4_points(self) -> list[Point]:
        return [Point(FIG4_TX_POWER_DBM, k) for k in self.ris_elements]

    def runs(self, method: str, point: Point) -> bool:
        """Whether ``method`` is evaluated at ``point`` under this budget."""
        m = METHODS[method]
        if not m.trained:
            return True
        if point == PAPER_POINT and method in FIG2_METHODS:
            return True
        if (
            point.ris_elements == PAPER_RIS_ELEMENTS
            and method in FIG3_METHODS
            and point.tx_power_dbm in self.trained_tx_powers_dbm
        ):
            return True
        return (
            point.tx_power_dbm == FIG4_TX_POWER_DBM
            and method in FIG4_METHODS
            and point.ris_elements in self.trained_ris_elements
        )

    def cells(self) -> list[tuple[str, Point]]:
        """Every (method, point) to evaluate, each once, in a stable order."""
        want: list[tuple[str, Point]] = [(m, PAPER_POINT) for m in PAPER_POINT_METHODS]
        want += [(m, p) for p in self.fig3_points() for m in FIG3_METHODS]
        want += [(m, p) for p in self.fig4_points() for m in FIG4_METHODS]
        seen: dict[tuple[str, Point], None] = {}
        for cell in want:
            if self.runs(*cell):
                seen.setdefault(cell)
        return list(seen)


FULL = Budget(
    name="full",
    seeds=3,
    train_episodes=750,
    eval_episodes=50,
    tx_powers_dbm=(0.0, 10.0, 20.0, 30.0),
    trained_tx_powers_dbm=(0.0, 10.0, 20.0, 30.0),
    ris_elements=(15, 30, 60, 120, 240),
    trained_ris_elements=(15, 30, 60, 120, 240),
    exhaustive_grid_m=1.0,
    exhaustive_mc_samples=32,
)
"""the paper's budget: N = 750 episodes (Table I), 3 seeds, every point, exhaustive on the 1 m
move grid (``configs/paper.yaml``)"""

QUICK = Budget(
    name="quick",
    seeds=2,
    train_episodes=300,
    eval_episodes=FIG5_EPISODES,
    tx_powers_dbm=(0.0, 10.0, 20.0),
    trained_tx_powers_dbm=(20.0,),
    ris_elements=(15, 60, 240),
    trained_ris_elements=(),
    exhaustive_grid_m=5.0,
    exhaustive_mc_samples=16,
)
"""budgeted for about 15 minutes on 2 CPU cores (measured: 6.3 min from a clean clone with another
job on the machine, before the marl_aris learner's two runs were added): 2 seeds, 300 training
episodes (MO-PPO reaches 90-93% of exhaustive search there), the 10 evaluation episodes Fig. 5
needs (the exact lambda search of the CSI baselines costs about 1 s per episode), baselines at 3
points per figure (K quadrupling, so that its small gains stay above the noise of 10 episodes),
the trained methods only at the paper point (20 dBm, the highest P_t of this budget, where the
paper's orderings are checked; 10 training runs of 40-70 s each, two at a time), exhaustive
search on a 5 m grid interpolated onto the 1 m move grid"""

BUDGETS = {b.name: b for b in (FULL, QUICK)}
"""budgets by name"""
