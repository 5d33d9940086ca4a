"""Flat actions for libraries that take one bounded Box, and a Gymnasium vector env.

* :class:`FlatActions` -- wraps the Gymnasium env (:func:`marl_aris.gym_env`): its
  ``Dict(move, phase, power)`` action becomes one ``Box(-1, 1, (n,))`` (and back, with
  :meth:`FlatActions.reverse_action`), so Stable-Baselines3's PPO and SAC and CleanRL-style
  scripts train on it unchanged.
* :class:`FlatParallelActions` -- the same per agent for the PettingZoo ParallelEnv
  (:func:`marl_aris.parallel_env`): every agent's action is a ``Box(-1, 1, (n_agent,))``.
* :class:`ArrayInfos` -- the ParallelEnv's infos as numpy arrays (TorchRL's ``PettingZooWrapper``
  builds tensor specs from them).
* :class:`FlatVectorEnv` -- a ``gymnasium.vector.VectorEnv`` of the joint mode over the batched
  simulator (through the training :class:`~marl_aris.envs.VectorEnv`), for
  ``gymnasium.vector``-based code at the batched speed.

**Flat layout** (:class:`FlatCodec`). The parts of a Dict space in its key order, each flattened:
a Box part of shape s is ``prod(s)`` entries, mapped affinely from [-1, 1] onto its bounds
(``phase`` onto [-pi, pi] rad, ``power`` onto [0.5, 1]); a ``Discrete(n)`` or ``MultiDiscrete``
part is one entry per decision with the contract's continuous encoding of a choice
(:func:`~marl_aris.spec.choice_from_continuous`: [-1, 1] is cut into n equal intervals,
0 left, 1 right, 2 down, 3 up, 4 hover for a move). So the joint agent of the paper (M = 1,
K = 120, P = 2) has n = 1 + 120 + 2 = 123 entries, a UAV agent 1 + K, a power agent 1.

**Padding-friendly bounds**: every flat Box is exactly [-1, 1], whatever the part. Padding the
agents' spaces to one shape (``supersuit.pad_action_space_v0``) therefore cannot widen any bound
into invalid values (a raw power Box [0.5, 1] padded beside a phase Box [-pi, pi] would become
[-pi, pi], and lambdas outside [0.5, 1] are refused by the env); the padded entries are dropped
by supersuit before the wrapper sees the action.

Values outside [-1, 1], NaN and entries that are not real numbers (complex, bool) are refused,
not clipped, with a one-line ``ValueError`` naming the entry, its part (and agent) and the value
passed (:func:`check_flat`; bounded actions are mapped, never clipped).
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import gymnasium
import numpy as np
import torch
from gymnasium import spaces
from gymnasium.vector import AutoresetMode, VectorEnv
from pettingzoo.utils import BaseParallelWrapper

from marl_aris.config import load_config
from marl_aris.config.loader import ConfigSource
from marl_aris.envs.single import env_config
from marl_aris.envs.vector import VectorEnv as TrainingVectorEnv
from marl_aris.errors import ConfigError
from marl_aris.seeding import combined_seed
from marl_aris.spec import choice_from_continuous, flat_bounds, split_flat

FLAT_LOW, FLAT_HIGH = -1.0, 1.0
"""bounds of every flat action entry"""


def _unit(x: np.ndarray) -> np.ndarray:
    """[-1, 1] -> [0, 1]."""
    return (np.asarray(x, dtype=np.float64) - FLAT_LOW) / (FLAT_HIGH - FLAT_LOW)


def check_flat(x: np.ndarray, who: str, part_of=None) -> None:
    """Refuse flat actions ``x [..., n]`` that are not real numbers in [FLAT_LOW, FLAT_HIGH].

    Raises:
        ValueError: one line naming ``who``: a dtype that is not float or int (complex, bool,
            objects), or the first entry outside the flat bound or NaN, with its index, its part
            (``part_of(i)`` of the last index, when given) and the value passed.
    """
    if x.dtype.kind not in "fiu":
        raise ValueError(f"{who} must be real numbers (float or int), got dtype {x.dtype}")
    bad = ~((x >= FLAT_LOW) & (x <= FLAT_HIGH))  # NaN fails both
    if bad.any():
        index = np.unravel_index(int(np.flatnonzero(bad)[0]), x.shape)
        part = part_of(int(index[-1])) if part_of is not None else None
        where = [int(i) for i in index] if x.ndim > 1 else int(index[0])
        raise ValueError(
            f"{who}: entry {where}{f' ({part})' if part is not None else ''} is "
            f"{x[index].item()!r}, outside the flat bound [{FLAT_LOW:g}, {FLAT_HIGH:g}]"
        )


class FlatCodec:
    """One gymnasium action space <-> a flat ``Box(-1, 1, (n,))`` (module docstring).

    Args:
        space: a ``Dict`` of ``Box``, ``Discrete`` and ``MultiDiscrete`` parts, or one such part.

    Attributes:
        space: the flat Box.
        size: n.
    """

    def __init__(self, space: spaces.Space):
        self.original = space
        items = space.spaces.items() if isinstance(space, spaces.Dict) else [(None, space)]
        self._parts: list[tuple[Any, spaces.Space, slice]] = []
        o = 0
        for key, part in items:
            if isinstance(part, spaces.Box):
                n = int(np.prod(part.shape))
                if not (np.isfinite(part.low).all() and np.isfinite(part.high).all()):
                    raise ValueError(f"FlatCodec: part {key!r} has infinite bounds")
            elif isinstance(part, spaces.Discrete):
                n = 1
            elif isinstance(part, spaces.MultiDiscrete):
                n = int(np.prod(part.nvec.shape))
            else:
                raise ValueError(
                    f"FlatCodec: part {key!r} is a {type(part).__name__}; only Box, "
                    "Discrete and MultiDiscrete parts can be flattened"
                )
            self._parts.append((key, part, slice(o, o + n)))
            o += n
        self.size = o
        self.space = spaces.Box(FLAT_LOW, FLAT_HIGH, (o,), dtype=np.float32)

    def decode(self, x, who: str = "flat action") -> Any:
        """A flat action ``[n]`` -> an action of the original space (moves as int / int64).

        Raises:
            ValueError: one line naming ``who``: a shape other than ``(n,)``, entries that are
                not real numbers (complex, bool, objects), or an entry outside [-1, 1] or NaN
                (named with its part and value).
        """
        x = np.asarray(x)
        if x.shape != (self.size,):
            raise ValueError(f"{who} needs shape ({self.size},), got {x.shape}")
        self.check(x, who)
        out = {}
        for key, part, sl in self._parts:
            u = _unit(x[sl])
            if isinstance(part, spaces.Box):
                low, high = part.low.reshape(-1), part.high.reshape(-1)
                value: Any = (low + u * (high - low)).astype(part.dtype).reshape(part.shape)
            else:
                n = int(part.n) if isinstance(part, spaces.Discrete) else part.nvec.reshape(-1)
                choice = _choices(u, n)
                value = (
                    int(choice[0]) if isinstance(part, spaces.Discrete) else choice.reshape(part.nvec.shape)
                )
            out[key] = value
        return out[None] if None in out else out

    def check(self, x: np.ndarray, who: str = "flat action") -> None:
        """:func:`check_flat` of a flat action ``[n]``, naming the part of a bad entry."""
        check_flat(x, who, lambda i: next(key for key, _, sl in self._parts if sl.start <= i < sl.stop))

    def encode(self, action) -> np.ndarray:
        """An action of the original space -> its flat ``[n]`` float32 (a choice at the centre of
        its interval)."""
        flat = np.empty(self.size, dtype=np.float64)
        for key, part, sl in self._parts:
            v = np.asarray(action if key is None else action[key], dtype=np.float64).reshape(-1)
            if isinstance(part, spaces.Box):
                low, high = part.low.reshape(-1), part.high.reshape(-1)
                u = (v - low) / (high - low)
            else:
                n = int(part.n) if isinstance(part, spaces.Discrete) else part.nvec.reshape(-1)
                u = (v + 0.5) / n
            flat[sl] = FLAT_LOW + u * (FLAT_HIGH - FLAT_LOW)
        return flat.astype(np.float32)


def _autoreset_mode(mode) -> AutoresetMode:
    """``mode`` as an ``AutoresetMode`` (given as one, by name or by value, any case)."""
    if isinstance(mode, AutoresetMode):
        return mode
    for m in AutoresetMode:
        if isinstance(mode, str) and mode.replace("_", "").lower() in (
            m.name.replace("_", "").lower(),
            m.value.lower(),
        ):
            return m
    raise ValueError(f"autoreset_mode must be one of {[m.name for m in AutoresetMode]}, got {mode!r}")


def _choices(u: np.ndarray, n) -> np.ndarray:
    """``u`` in [0, 1] -> choices of ``n`` (int or per entry) by the contract's encoding."""
    n_arr = np.broadcast_to(np.asarray(n, dtype=np.float64), u.shape)
    x = torch.from_numpy(np.ascontiguousarray(u * n_arr))
    out = np.empty(u.shape, dtype=np.int64)
    for count in np.unique(n_arr):  # one call per distinct choice count (one for the moves)
        sel = n_arr == count
        out[sel] = choice_from_continuous(x[torch.from_numpy(sel)], int(count)).numpy()
    return out


class FlatActions(gymnasium.ActionWrapper):
    """The Gymnasium env with one flat ``Box(-1, 1, (n,))`` action (module docstring).

    ``FlatActions(marl_aris.gym_env(...))``; :meth:`action` maps a flat action to the env's
    Dict action, :meth:`reverse_action` back (a move at the centre of its interval).
    """

    def __init__(self, env: gymnasium.Env):
        super().__init__(env)
        self.codec = FlatCodec(env.action_space)
        self.action_space = self.codec.space

    def action(self, action):
        return self.codec.decode(action)

    def reverse_action(self, action):
        return self.codec.encode(action)


class FlatParallelActions(BaseParallelWrapper):
    """The PettingZoo ParallelEnv with a flat ``Box(-1, 1, (n_agent,))`` action per agent
    (module docstring); :meth:`decode` / :meth:`encode` convert one agent's action."""

    def __init__(self, env):
        super().__init__(env)
        self._codecs = {a: FlatCodec(env.action_space(a)) for a in env.possible_agents}

    def action_space(self, agent: str) -> spaces.Box:
        return self._codecs[agent].space

    def decode(self, agent: str, action) -> Any:
        return self._codecs[agent].decode(action, f"flat action of agent {agent!r}")

    def encode(self, agent: str, action) -> np.ndarray:
        return self._codecs[agent].encode(action)

    def step(self, actions: Mapping):
        return self.env.step({a: self.decode(a, x) if a in self._codecs else x for a, x in actions.items()})


def array_info(info: Mapping) -> dict:
    """One agent's info with every ``{name: value}`` mapping as a numpy array in its key order
    (``rates`` [U] in user order c0.., f0..; ``qos_violation`` [U]; ``safety_violation`` [M];
    ``sic_ok`` [F]; ``lambdas`` [P]) and every scalar as a 0-d array."""
    return {k: np.asarray(list(v.values()) if isinstance(v, Mapping) else v) for k, v in info.items()}


class ArrayInfos(BaseParallelWrapper):
    """The ParallelEnv with array infos (:func:`array_info`), for libraries that build tensor
    specs from them: TorchRL's ``PettingZooWrapper`` (and BenchMARL through it) need every info
    value to be a tensor-like, and read the keys from ``reset()``'s infos."""

    def reset(self, seed: int | None = None, options: dict | None = None):
        obs, infos = self.env.reset(seed=seed, options=options)
        return obs, {a: array_info(i) for a, i in infos.items()}

    def step(self, actions: Mapping):
        obs, rewards, terminations, truncations, infos = self.env.step(actions)
        return obs, rewards, terminations, truncations, {a: array_info(i) for a, i in infos.items()}


class FlatVectorEnv(VectorEnv):
    """N joint-mode environments as a ``gymnasium.vector.VectorEnv`` over the batched simulator.

    ``FlatVectorEnv(...)``, or ``gymnasium.make_vec("marl_aris/ArisCompNoma-v0", N,
    vectorization_mode="vector_entry_point", config=..., overrides=...)`` after ``import
    marl_aris`` (the registered vector entry point).

    Args:
        config: a YAML path, dict or Config with ``agents.mode: joint`` (None: the paper's).
        overrides: ``{"dotted.key": value}`` as ``--set``.
        num_envs: N.
        device: torch device of the simulator (observations and rewards come back as numpy).
        seed: seed of the noise stream until ``reset(seed=...)`` (default ``train.seed``).
        autoreset_mode: a ``gymnasium.vector.AutoresetMode`` (or its name or value, e.g.
            ``"next_step"``): ``NEXT_STEP`` (default, gymnasium's own vector envs' mode, the one
            ``NormalizeObservation`` and the other stateful vector wrappers accept),
            ``SAME_STEP`` or ``DISABLED`` (below).
        max_episode_steps: as gymnasium's ``TimeLimit``: episodes last min(T,
            ``max_episode_steps``) slots (``make_vec`` passes the registered 250); None or -1:
            T = ``scenario.slots``.

    Spaces: ``single_observation_space`` is the Gymnasium env's (the paper's state, float32);
    ``single_action_space`` is ``Box(-1, 1, (H + C,))``, the joint group's flat action of the
    agent contract (:func:`~marl_aris.spec.flat_bounds`) rescaled to [-1, 1]: the M moves
    (continuous encoding), then the active phase parameters (``agents.phase_param``), then the
    P lambdas; parts a config does not use are not in it (unlike :class:`FlatActions`, which
    flattens the Gymnasium env's always-complete Dict). An entry outside [-1, 1] or NaN is a
    ``ValueError`` naming it.

    Autoreset (``metadata["autoreset_mode"]``). Every episode lasts T slots and all N are
    truncated in the same step, which returns the last observations of the episodes:

    * ``NEXT_STEP``: the next ``step`` ignores its actions and starts the new episodes: their
      first observations, reward 0, ``terminated`` and ``truncated`` False, the reset infos;
    * ``SAME_STEP``: the truncating step returns the first observations of the new episodes
      instead, the last ones in ``infos["final_obs"]`` (mask ``infos["_final_obs"]``);
    * ``DISABLED``: call ``reset()`` before stepping again.

    ``terminated`` is always False. ``infos`` after a step: numpy arrays ``sum_rate`` [N],
    ``rates`` [N, U], ``qos_violation`` [N, U], ``safety_violation`` [N, M], ``sic_ok`` [N, F],
    ``lam`` [N, I], ``t`` [N]; ``reset`` returns the same keys (as
    :meth:`~marl_aris.envs.single.SingleEnv.reset_info`: zeros, no violation, SIC holding, the
    initial lambdas).

    ``reset(seed=s)`` reseeds the one noise stream of the N environments; a list of N seeds is
    taken too (gymnasium's per-environment form): ``[s, s + 1, ..., s + N - 1]`` is the same as
    ``seed=s`` (what gymnasium's vector envs expand an integer to), any other list of integers
    seeds the stream with a number derived from the whole list (``numpy.random.SeedSequence``),
    and a list of None does not reseed.
    """

    metadata = {"autoreset_mode": AutoresetMode.NEXT_STEP, "render_modes": []}

    def __init__(
        self,
        config: ConfigSource = None,
        overrides: dict | list[str] | None = None,
        num_envs: int = 1,
        device: torch.device | str = "cpu",
        seed: int | None = None,
        autoreset_mode: AutoresetMode | str = AutoresetMode.NEXT_STEP,
        max_episode_steps: int | None = None,
    ):
        mode = _autoreset_mode(autoreset_mode)
        cfg = env_config(config, overrides)  # applies MARL_ARIS_THREADS
        if cfg.agents.mode != "joint":
            raise ConfigError(f"agents.mode: FlatVectorEnv is the joint agent; got {cfg.agents.mode!r}")
        if max_episode_steps is not None and max_episode_steps != -1:
            if (
                isinstance(max_episode_steps, bool)
                or not isinstance(max_episode_steps, (int, np.integer))
                or max_episode_steps < 1
            ):
                raise ValueError(
                    f"max_episode_steps must be None, -1 or an integer >= 1, got {max_episode_steps!r}"
                )
            if max_episode_steps < cfg.scenario.slots:
                cfg = load_config(cfg, {"scenario.slots": int(max_episode_steps)})
        self.cfg = cfg
        self.metadata = {**type(self).metadata, "autoreset_mode": mode}
        self._venv = TrainingVectorEnv(cfg, num_envs, device, seed=cfg.train.seed if seed is None else seed)
        self._spec = self._venv.groups["joint"]
        self.num_envs = num_envs
        from marl_aris.envs.spaces import joint_state_space

        self.single_observation_space = joint_state_space(self._venv.sim)
        low, high = flat_bounds(self._spec, self._venv.sim.dtype, self._venv.device)
        self._low, self._span = low, high - low
        self.single_action_space = spaces.Box(FLAT_LOW, FLAT_HIGH, (low.numel(),), dtype=np.float32)
        self.observation_space = gymnasium.vector.utils.batch_space(self.single_observation_space, num_envs)
        self.action_space = gymnasium.vector.utils.batch_space(self.single_action_space, num_envs)
        self._next_episode: tuple[np.ndarray, dict] | None = None  # NEXT_STEP: what the next step returns
        self._ended = False  # DISABLED: the episodes are over until reset()

    @property
    def sim(self):
        """The underlying :class:`~marl_aris.sim.BatchedSimulator`."""
        return self._venv.sim

    def _numpy(self, x: torch.Tensor) -> np.ndarray:
        return x.detach().to(torch.float32).cpu().numpy()

    def _infos(self, out=None) -> dict:
        s, N = self._venv.sim, self.num_envs
        if out is None:
            z = lambda *shape, dtype=np.float32: np.zeros((N, *shape), dtype=dtype)  # noqa: E731
            return {
                "sum_rate": z(),
                "rates": z(s.U),
                "qos_violation": z(s.U, dtype=bool),
                "safety_violation": z(s.M, dtype=bool),
                "sic_ok": np.ones((N, s.F), dtype=bool),
                "lam": self._numpy(s.lam),
                "t": s.t.cpu().numpy(),
            }
        return {
            "sum_rate": self._numpy(out.sum_rate),
            "rates": self._numpy(out.rates),
            "qos_violation": out.qos_violation.cpu().numpy(),
            "safety_violation": out.safety_violation.cpu().numpy(),
            "sic_ok": out.sic_ok.cpu().numpy(),
            "lam": self._numpy(out.lam),
            "t": out.t.cpu().numpy(),
        }

    def reset(self, *, seed: int | list[int | None] | None = None, options: dict | None = None):
        """Reset all N environments; ``seed`` (an integer or a list of N, class docstring)
        reseeds the noise stream. ``options`` may hold gymnasium's ``reset_mask`` [N] bool,
        which must be all True: the N episodes end together, so they restart together."""
        seed = self._stream_seed(seed)
        mask = None if options is None else options.get("reset_mask")
        if mask is not None and not np.all(mask):
            raise ValueError(
                "reset_mask: FlatVectorEnv's N episodes end together and restart "
                "together; give no mask or an all-True one"
            )
        super().reset(seed=seed)
        _, state = self._venv.reset(seed=seed)
        self._next_episode, self._ended = None, False
        return self._numpy(state), self._infos()

    def _stream_seed(self, seed) -> int | None:
        """The noise stream's seed of ``reset(seed=...)`` (class docstring)."""
        if not isinstance(seed, (list, tuple, np.ndarray)):
            return seed
        seeds = list(seed)
        if len(seeds) != self.num_envs:
            raise ValueError(
                f"reset(seed=[...]) needs one seed per environment ({self.num_envs}), got {len(seeds)}"
            )
        if all(x is None for x in seeds):
            return None
        ints = [
            isinstance(x, (int, np.integer)) and not isinstance(x, (bool, np.bool_)) and x >= 0 for x in seeds
        ]
        if not all(ints):
            raise ValueError(
                f"reset(seed=[...]): every seed must be an integer >= 0 (or every one "
                f"None: the N environments share one noise stream), got {seeds!r}"
            )
        first = int(seeds[0])
        if [int(x) for x in seeds] == list(range(first, first + self.num_envs)) and first < 2**63:
            return first
        return combined_seed(seeds)

    def step(self, actions):
        """One slot of the N environments: ``actions`` ``[N, H + C]`` in [-1, 1] (autoreset:
        class docstring)."""
        N = self.num_envs
        if self._next_episode is not None:  # NEXT_STEP: this step starts the new episodes
            obs, infos = self._next_episode
            self._next_episode = None
            return (
                obs,
                np.zeros(N, dtype=np.float32),
                np.zeros(N, dtype=bool),
                np.zeros(N, dtype=bool),
                infos,
            )
        if self._ended:
            raise RuntimeError("the episodes are over (autoreset_mode DISABLED): call reset() first")
        actions = np.asarray(actions)
        check_flat(actions, "FlatVectorEnv actions")
        x = torch.as_tensor(actions, dtype=self._low.dtype, device=self._venv.device)
        if x.shape != (N, self._low.numel()):
            raise ValueError(f"actions need shape {(N, self._low.numel())}, got {tuple(x.shape)}")
        x = self._low + self._span * (x - FLAT_LOW) / (FLAT_HIGH - FLAT_LOW)
        with torch.no_grad():
            vs = self._venv.step({"joint": split_flat(self._spec, x.unsqueeze(1))})
        truncated = vs.truncated.cpu().numpy()
        infos = self._infos(vs.out)
        obs = self._numpy(vs.state)
        mode = self.metadata["autoreset_mode"]
        if vs.final_state is not None:
            final = self._numpy(vs.final_state)
            if mode == AutoresetMode.SAME_STEP:
                infos["final_obs"] = final
                infos["_final_obs"] = truncated.copy()
            else:
                if mode == AutoresetMode.NEXT_STEP:
                    self._next_episode = (obs, self._infos())
                self._ended = mode == AutoresetMode.DISABLED
                obs = final
        return obs, self._numpy(vs.reward), np.zeros(N, dtype=bool), truncated, infos

    def close_extras(self, **kwargs) -> None:
        if hasattr(self, "_venv"):  # not when __init__ raised
            self._venv.close()


__all__ = [
    "FLAT_HIGH",
    "FLAT_LOW",
    "ArrayInfos",
    "FlatActions",
    "FlatCodec",
    "FlatParallelActions",
    "FlatVectorEnv",
    "check_flat",
]
