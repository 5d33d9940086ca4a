"""Exhaustive search, the paper's "optimal" reference (docs/baselines.md).

1. **Reward map.** On a grid over A (spacing ``baseline.grid_m``, anchored at the UAV start), the
   expected per-slot reward of an ARIS hovering in each cell, estimated by Monte Carlo over
   ``baseline.mc_samples`` fading draws, each with CSI-aware co-phasing and the best lambda on the
   fine grid (what the ``closed_form`` policy does at its position; the map uses the
   coarse-to-fine lambda search for speed, the policy the exact one). Every cell uses the
   same draws (common random numbers), so the path follows geometry rather than sampling noise.
   When ``grid_m`` is coarser than ``scenario.step_m`` the map is interpolated bilinearly onto the
   move grid.
2. **Trajectory.** Dynamic programming over the move grid for the T-slot path of unit moves from
   the start that maximises the summed expected reward, moving only through legal cells (inside
   A, outside every forbidden disk): ``V_t(x) = max_{y in N(x)} r(y) + V_{t+1}(y)``, where N(x) is x
   and its four neighbours (the reward of slot t is earned at the position after its move).
3. **Policy.** Follows the path; every slot co-phases with CSI and searches the best lambda.

The plan depends only on the layout and the radio/system settings, so it is cached on disk
(``$MARL_ARIS_CACHE``, default ``~/.cache/marl_aris``) under a digest of what it was computed
from (layout, config, seed, code version; :func:`plan_digest`). A cached plan is checked before
it is used (:func:`load_cached_plan`): a stale, altered or damaged file is recomputed, and a cache
that cannot be written means no cache, not a failure.
Only one UAV is supported (a joint search over M paths grows as 5^(M T)).

**Moving users** (``scenario.user_mobility``): no path can be planned for users whose walk is
random, so exhaustive search becomes a *per-slot best move* (labelled so in every report): each
slot, the move of the five whose position has the highest expected reward, estimated as in the
reward map (``baseline.mc_samples`` common fading draws, fresh each slot, CSI-aware co-phasing and
the coarse-to-fine lambda search) at the users' positions at the start of the slot
(:class:`GreedyPlanner`); illegal moves are never chosen. Then co-phasing and the exact lambda
search on the slot's CSI, as with a plan. It is a myopic reference, not an upper bound.
"""

from __future__ import annotations

import dataclasses
import hashlib
import io
import json
import logging
import math
import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch

from marl_aris.config import Config, config_to_dict, load_config
from marl_aris.errors import UserError
from marl_aris.io import atomic_write_bytes
from marl_aris.physics.mobility import MOVES, apply_moves
from marl_aris.policies import Action, Policy
from marl_aris.scenario.build import build_layout
from marl_aris.scenario.layout import Layout
from marl_aris.seeding import generator
from marl_aris.sim.simulator import BatchedSimulator

log = logging.getLogger("marl_aris.exhaustive")

ROWS_PER_CHUNK = 4096
"""simulator rows (cells x fading draws) evaluated at once"""
CACHE_VERSION = 3
"""bump when the plan computation or the cache format changes (the code version, a digest of the
source, changes with every edit anyway)"""


@dataclass
class ExhaustivePlan:
    """The exhaustive-search result for one layout.

    Attributes:
        xs, ys: ``[Gx]``, ``[Gy]`` move-grid coordinates in metres.
        reward_map: ``[Gy, Gx]`` expected per-slot reward of hovering in each cell (-inf where
            illegal).
        moves: ``[T]`` long, the move index of each slot (0 left, 1 right, 2 down, 3 up, 4 hover).
        path: ``[T, 2]`` metres, the position after each slot's move.
        expected_return: sum of the reward map along the path (expected episode reward).
    """

    xs: torch.Tensor
    ys: torch.Tensor
    reward_map: torch.Tensor
    moves: torch.Tensor
    path: torch.Tensor
    expected_return: float


def _axis(start: float, half: float, step: float) -> torch.Tensor:
    """Grid coordinates ``start + k step`` that lie in [-half, half]."""
    lo = -int(np.floor((start + half) / step + 1e-9))
    hi = int(np.floor((half - start) / step + 1e-9))
    return start + step * torch.arange(lo, hi + 1, dtype=torch.float64)


def reward_map(cfg: Config, xs: torch.Tensor, ys: torch.Tensor, seed: int,
               device: torch.device | str = "cpu") -> torch.Tensor:
    """Monte Carlo expected per-slot reward ``[Gy, Gx]`` of hovering at every grid cell."""
    mc = cfg.baseline.mc_samples
    gx, gy = torch.meshgrid(xs, ys, indexing="xy")
    cells = torch.stack([gx.flatten(), gy.flatten()], -1)  # [C, 2]
    per_chunk = max(ROWS_PER_CHUNK // mc, 1)
    sim = BatchedSimulator(cfg, per_chunk * mc, device, seed=seed, prefetch=False)
    # common random numbers: every cell sees the same mc fading draws, so the map's
    # differences between cells come from geometry, not from sampling noise
    gen = generator(seed, sim.device)
    draws = torch.randn(mc, sim.noise.width, dtype=sim.cdtype, device=sim.device, generator=gen)
    use_search = cfg.system.access == "noma"

    def fast_search(gain, gain_int):  # coarse-to-fine: ~99.9% of the grid optimum, ~40x cheaper
        return sim.lambda_search(gain, gain_int, exact=False)

    total = torch.empty(len(cells), dtype=torch.float64)
    for start in range(0, len(cells), per_chunk):
        chunk = cells[start:start + per_chunk]
        n = len(chunk)
        uav = chunk.repeat_interleave(mc, 0).to(sim.dtype).to(sim.device)
        if n < per_chunk:  # pad the last chunk to the simulator's batch size
            uav = torch.cat([uav, uav[:1].expand(sim.num_envs - len(uav), -1)])
        channels = sim.draw_channels(uav.unsqueeze(1), draws.repeat(per_chunk, 1))
        out = sim.finish(channels, sim.cophase, fast_search if use_search else None)
        total[start:start + n] = out.reward[: n * mc].view(n, mc).double().mean(1).cpu()
    sim.close()
    return total.view(len(ys), len(xs))


def bilinear(coarse: torch.Tensor, cx: torch.Tensor, cy: torch.Tensor, xs: torch.Tensor,
             ys: torch.Tensor) -> torch.Tensor:
    """``coarse [Gy', Gx']`` given on the axes (cx, cy), sampled bilinearly at the coordinates
    (xs, ys) -> ``[Gy, Gx]``; beyond the coarse grid's extent the edge value is held."""

    def normalised(at: torch.Tensor, axis: torch.Tensor) -> torch.Tensor:  # axis ends -> -1, +1
        span = axis[-1] - axis[0]
        return (at - axis[0]) / span * 2.0 - 1.0 if span > 0 else torch.zeros_like(at)

    gx, gy = torch.meshgrid(normalised(xs, cx), normalised(ys, cy), indexing="xy")
    where = torch.stack([gx, gy], -1).to(coarse.dtype)[None]  # [1, Gy, Gx, 2], (x, y) order
    return torch.nn.functional.grid_sample(coarse[None, None], where, mode="bilinear",
                                           padding_mode="border", align_corners=True)[0, 0]


def legal_mask(cfg: Config, layout, xs: torch.Tensor, ys: torch.Tensor) -> torch.Tensor:
    """``[Gy, Gx]`` bool: inside A and outside every forbidden disk."""
    gx, gy = torch.meshgrid(xs, ys, indexing="xy")
    half = layout.area_m / 2.0
    ok = (gx.abs() <= half + 1e-9) & (gy.abs() <= half + 1e-9)
    for ox, oy in layout.obstacles_xy:
        ok &= (gx - ox) ** 2 + (gy - oy) ** 2 >= cfg.scenario.forbidden_radius_m ** 2
    return ok


def best_path(r: torch.Tensor, start_ij: tuple[int, int], T: int) -> tuple[torch.Tensor, float]:
    """Dynamic programming for the best T-slot path of unit moves on the grid.

    Args:
        r: ``[Gy, Gx]`` per-slot reward of each cell, -inf where illegal.
        start_ij: (row, column) of the start cell.
        T: slots.

    Returns:
        ``moves [T]`` long (indices into :data:`~marl_aris.physics.mobility.MOVES`) and the
        summed reward along the path.
    """
    Gy, Gx = r.shape
    offsets = [(int(dy), int(dx)) for dx, dy in MOVES]  # (row, col) offset of each move
    V = torch.zeros(Gy, Gx, dtype=torch.float64)
    choice = torch.empty(T, Gy, Gx, dtype=torch.long)
    neg = torch.full((Gy + 2, Gx + 2), float("-inf"), dtype=torch.float64)
    for t in range(T - 1, -1, -1):
        padded = neg.clone()
        padded[1:-1, 1:-1] = r + V
        cand = torch.stack([padded[1 + dy: 1 + dy + Gy, 1 + dx: 1 + dx + Gx] for dy, dx in offsets])
        V, choice[t] = cand.max(0)
    moves = torch.empty(T, dtype=torch.long)
    i, j = start_ij
    for t in range(T):
        m = int(choice[t, i, j])
        moves[t] = m
        i, j = i + offsets[m][0], j + offsets[m][1]
    return moves, float(V[start_ij])


# ---------------------------------------------------------------------------------------------
# the plan cache
# ---------------------------------------------------------------------------------------------


def _code_version() -> str:
    """SHA-256 of the package version and of the source of everything a plan is computed from
    (physics, scenario, simulator and this module): a change to any of them is a new plan."""
    global _CODE_VERSION
    if _CODE_VERSION is None:
        import marl_aris

        package = Path(marl_aris.__file__).parent
        files = sorted(f for sub in PLAN_SOURCES for f in (package / sub).glob("*.py"))
        h = hashlib.sha256(marl_aris.__version__.encode())
        for f in [*files, Path(__file__)]:
            h.update(f.name.encode() + b"\0" + f.read_bytes())
        _CODE_VERSION = h.hexdigest()
    return _CODE_VERSION


_CODE_VERSION: str | None = None
PLAN_SOURCES = ("physics", "scenario", "sim")
"""sub-packages of marl_aris whose code a plan depends on (with this module)"""


def plan_digest(cfg: Config, layout: Layout, seed: int) -> str:
    """SHA-256 of what a plan is computed from: the layout's positions, the config sections that
    decide the reward (``scenario``, ``channel``, ``system``; ``baseline`` grid, samples and
    lambda grid), the Monte Carlo seed, :data:`CACHE_VERSION` and the code version."""
    d = config_to_dict(cfg)
    inputs = {k: d[k] for k in ("scenario", "channel", "system")}
    inputs["baseline"] = {k: d["baseline"][k] for k in ("lam_grid_step", "grid_m", "mc_samples")}
    inputs["layout"] = {k: (v.tolist() if isinstance(v, np.ndarray) else v)
                        for k, v in dataclasses.asdict(layout).items()}
    inputs.update(seed=seed, version=CACHE_VERSION, code=_code_version())
    return hashlib.sha256(json.dumps(inputs, sort_keys=True).encode()).hexdigest()


def cache_path(digest: str) -> Path:
    """``$MARL_ARIS_CACHE/exhaustive/<digest>.pt`` (default ``~/.cache/marl_aris``)."""
    root = Path(os.environ.get("MARL_ARIS_CACHE", Path.home() / ".cache" / "marl_aris"))
    return root / "exhaustive" / f"{digest[:CACHE_KEY_CHARS]}.pt"


CACHE_KEY_CHARS = 20
"""hex digits of the digest in a cache file's name (the whole digest is stored inside)"""


class DamagedPlan(Exception):
    """A cache file that cannot be used; the message says why."""


def _checksum(digest: str, body: dict) -> str:
    """SHA-256 keyed by :data:`CACHE_FORMAT` and the plan's ``digest`` (what it was computed
    from), over every entry of the plan (name, dtype, shape and bytes of each tensor): a file
    edited consistently, with a checksum of its map alone recomputed, or moved under another
    digest or format no longer matches."""
    h = hashlib.sha256(f"{CACHE_FORMAT}\0{digest}\0".encode())
    for key in sorted(body, key=str):
        value = body[key]
        h.update(f"{key}\0".encode())
        if isinstance(value, torch.Tensor):
            h.update(f"{value.dtype}{list(value.shape)}\0".encode())
            h.update(value.detach().cpu().contiguous().numpy().tobytes())
        else:
            h.update(f"{type(value).__name__}:{value!r}\0".encode())
    return h.hexdigest()


def _expect(ok: bool, what: str) -> None:
    if not ok:
        raise DamagedPlan(what)


def _tensor(data: dict, key: str, dtype: torch.dtype, shape: tuple[int, ...]) -> torch.Tensor:
    value = data.get(key)
    _expect(isinstance(value, torch.Tensor), f"{key} is not a tensor")
    _expect(value.dtype == dtype, f"{key} is {value.dtype}, not {dtype}")
    _expect(tuple(value.shape) == shape, f"{key} has shape {list(value.shape)}, not {list(shape)}")
    return value


def load_cached_plan(path: Path, digest: str, xs: torch.Tensor, ys: torch.Tensor,
                     legal: torch.Tensor, start_ij: tuple[int, int], T: int,
                     step_m: float) -> ExhaustivePlan:
    """Read a cached plan and check it against what this layout and config make of it.

    Checked: the file is a plan of this format computed from ``digest`` (layout, config, seed,
    code version); every entry has its dtype and shape; the grid axes are the layout's; the
    reward map is finite exactly on the legal cells (-inf elsewhere); the plan matches its
    checksum (keyed by format and digest, :func:`_checksum`);
    the moves lie in 0..4 and are the best path on the map (the dynamic programme is rerun,
    milliseconds next to the map's Monte Carlo); path and expected return follow from them.

    Raises:
        DamagedPlan: the first check that fails.
    """
    try:
        data = torch.load(path, weights_only=True)
    except Exception as exc:  # torch raises many types (and long messages) for a damaged file
        raise DamagedPlan(f"unreadable as a torch file: {type(exc).__name__}") from None
    _expect(isinstance(data, dict) and data.get("format") == CACHE_FORMAT, "not a plan of this release")
    _expect(data.get("digest") == digest, "computed from another layout, config or code version")
    body = data.get("plan")
    _expect(isinstance(body, dict) and set(body) == PLAN_KEYS, "incomplete")
    Gy, Gx = len(ys), len(xs)
    _expect(torch.equal(_tensor(body, "xs", torch.float64, (Gx,)), xs), "xs is not the layout's grid")
    _expect(torch.equal(_tensor(body, "ys", torch.float64, (Gy,)), ys), "ys is not the layout's grid")
    r = _tensor(body, "reward_map", torch.float64, (Gy, Gx))
    _expect(bool(torch.isfinite(r[legal]).all()) and bool((r[~legal] == -math.inf).all()),
            "reward_map is not finite exactly on the legal cells")
    _expect(data.get("checksum") == _checksum(digest, body), "the plan does not match its checksum")
    moves = _tensor(body, "moves", torch.int64, (T,))
    _expect(bool(((moves >= 0) & (moves < len(MOVES))).all()), f"moves outside 0..{len(MOVES) - 1}")
    best, ret = best_path(r, start_ij, T)
    _expect(torch.equal(moves, best), "moves are not the best path on the reward map")
    _expect(torch.equal(_tensor(body, "path", torch.float64, (T, 2)), _path(xs, ys, start_ij, moves, step_m)),
            "path does not follow the moves")
    value = body["expected_return"]
    _expect(isinstance(value, float) and math.isfinite(value) and value == ret,
            "expected_return is not the map's sum along the path")
    return ExhaustivePlan(**body)


CACHE_FORMAT = "marl_aris.exhaustive_plan.v4"
"""``format`` entry of a cache file: ``{"format", "digest", "checksum", "plan"}``"""
PLAN_KEYS = {f.name for f in dataclasses.fields(ExhaustivePlan)}


def _path(xs: torch.Tensor, ys: torch.Tensor, start_ij: tuple[int, int], moves: torch.Tensor,
          step_m: float) -> torch.Tensor:
    """``[T, 2]`` metres, the position after each move from the start cell."""
    start = torch.stack([xs[start_ij[1]], ys[start_ij[0]]])
    return start + (torch.tensor(MOVES, dtype=torch.float64)[moves] * step_m).cumsum(0)


def _store(path: Path, digest: str, result: ExhaustivePlan) -> None:
    """Write the plan to the cache; a cache that cannot be written is no cache, not a failure."""
    buf = io.BytesIO()
    torch.save({"format": CACHE_FORMAT, "digest": digest,
                "checksum": _checksum(digest, dict(result.__dict__)), "plan": dict(result.__dict__)}, buf)
    try:
        atomic_write_bytes(path, buf.getvalue())
    except OSError as exc:
        log.warning("exhaustive search: cannot write the plan cache %s (%s); running without it",
                    exc.filename or path, exc.strerror or exc)


def plan(cfg: Config, seed: int = 0, device: torch.device | str = "cpu",
         cache: bool = True) -> ExhaustivePlan:
    """Compute (or load from the cache) the exhaustive-search plan for ``cfg``'s layout.

    A cache file is used only when :func:`load_cached_plan` accepts it; a stale or damaged one
    is recomputed and replaced (one warning line on stderr says why), and a cache folder that
    cannot be written leaves the plan uncached."""
    if cfg.scenario.num_uavs != 1:
        raise UserError("exhaustive search supports scenario.num_uavs = 1 "
                        f"(got {cfg.scenario.num_uavs})")
    if cfg.scenario.resample_layout:
        raise UserError("exhaustive search needs a fixed layout (scenario.resample_layout: false)")
    cfg = load_config(cfg, {"agents.phase_mode": "learned", "agents.trajectory": "learned"})
    layout = build_layout(cfg.scenario)
    start = layout.uav_start_xy[0]
    half, step, g = layout.area_m / 2.0, cfg.scenario.step_m, cfg.baseline.grid_m
    xs, ys = _axis(start[0], half, step), _axis(start[1], half, step)
    legal = legal_mask(cfg, layout, xs, ys)
    start_ij = (int(torch.argmin((ys - start[1]).abs())), int(torch.argmin((xs - start[0]).abs())))
    T = cfg.scenario.slots
    digest = plan_digest(cfg, layout, seed)
    path = cache_path(digest)
    if cache and path.exists():
        try:
            return load_cached_plan(path, digest, xs, ys, legal, start_ij, T, step)
        except DamagedPlan as exc:
            log.warning("exhaustive search: ignoring the cached plan %s (%s); recomputing it",
                        path, exc)
    if abs(g - step) < 1e-9:
        r = reward_map(cfg, xs, ys, seed, device)
    else:  # Monte Carlo on the coarse grid, bilinear onto the move grid
        cx, cy = _axis(start[0], half, g), _axis(start[1], half, g)
        r = bilinear(reward_map(cfg, cx, cy, seed, device), cx, cy, xs, ys)
    r = torch.where(legal, r, torch.tensor(float("-inf"), dtype=r.dtype))
    moves, ret = best_path(r, start_ij, T)
    result = ExhaustivePlan(xs, ys, r, moves, _path(xs, ys, start_ij, moves, step), ret)
    if cache:
        _store(path, digest, result)
    return result


MOBILE_LABEL = "per-slot best move"
"""what exhaustive search is with moving users (see the module docstring)"""


class GreedyPlanner:
    """The per-slot best move of every environment of ``sim`` (moving users; module docstring).

    Args:
        sim: the simulator of the episodes (one UAV).
        seed: seed of the Monte Carlo fading draws.
    """

    def __init__(self, sim: BatchedSimulator, seed: int):
        self.sim = sim
        self.mc = sim.cfg.baseline.mc_samples
        self.candidates = len(MOVES)
        cfg = load_config(sim.cfg, {"scenario.user_mobility": "none"})  # users placed by hand
        self.eval = BatchedSimulator(cfg, sim.num_envs * self.candidates * self.mc, sim.device,
                                     seed=seed, prefetch=False, layout=sim.layout)
        self.gen = generator(seed, sim.device)

    def moves(self) -> torch.Tensor:
        """``[N, 1]`` long: the best legal move of every environment this slot."""
        sim, ev, C, mc = self.sim, self.eval, self.candidates, self.mc
        N = sim.num_envs
        move = torch.arange(C, device=sim.device).expand(N, C)
        pos = sim.uav_xy.expand(N, C, 2).reshape(N * C, 1, 2)
        sc = sim.cfg.scenario
        new, bad = apply_moves(pos, move.reshape(N * C, 1), sc.step_m, sim.half_area_m,
                               sim.obstacles_xy.repeat_interleave(C, 0), sc.forbidden_radius_m,
                               sc.uav_separation_m, sim.no_fly.repeat_interleave(C, 0))
        ev.place_users(sim.user_xy.repeat_interleave(C * mc, 0))
        draws = torch.randn(mc, ev.noise.width, dtype=ev.cdtype, device=ev.device,
                            generator=self.gen)
        channels = ev.draw_channels(new.repeat_interleave(mc, 0), draws.repeat(N * C, 1))

        def fast_search(gain, gain_int):
            return ev.lambda_search(gain, gain_int, exact=False)

        lam = fast_search if sim.cfg.system.access == "noma" else None
        reward = ev.finish(channels, ev.cophase, lam).reward.view(N, C, mc).double().mean(-1)
        reward = reward.masked_fill(bad.view(N, C), float("-inf"))
        return reward.argmax(-1, keepdim=True)


class ExhaustivePolicy(Policy):
    """Follow the exhaustive-search path; CSI-aware co-phasing and best lambda every slot (with
    moving users the per-slot best move, :class:`GreedyPlanner`)."""

    name = "exhaustive"
    overrides = {"agents.phase_mode": "learned", "agents.trajectory": "learned"}

    def __init__(self, plan_seed: int = 0):
        self.plan_seed = plan_seed

    @classmethod
    def from_seed(cls, seed: int) -> ExhaustivePolicy:
        """The plan of Monte Carlo seed ``seed``: exhaustive search's plan varies with the
        seed like a training seed (the reproduction's figures)."""
        return cls(plan_seed=seed)

    def reset(self, sim: BatchedSimulator, seed: int) -> None:
        self.greedy = None
        if sim.mobile:
            if sim.M != 1 or sim.cfg.scenario.resample_layout:
                raise UserError("exhaustive search supports scenario.num_uavs = 1 and a fixed "
                                f"layout (got {sim.M} UAVs, resample_layout "
                                f"{sim.cfg.scenario.resample_layout})")
            self.greedy = GreedyPlanner(sim, self.plan_seed)
            self.variant = MOBILE_LABEL
            return
        self.variant = None
        self.plan = plan(sim.cfg, self.plan_seed, sim.device)
        self.moves = self.plan.moves.to(sim.device)

    def act(self, sim: BatchedSimulator) -> Action:
        lam = sim.lambda_search if sim.cfg.system.access == "noma" else None
        if self.greedy is not None:
            return Action(self.greedy.moves(), sim.cophase, lam)
        t = int(sim.t[0])  # every environment of a batch runs in lockstep
        move = self.moves[t].expand(sim.num_envs, 1)
        return Action(move.contiguous(), sim.cophase, lam)
