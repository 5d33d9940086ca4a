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

**Several UAVs** (M > 1): a joint search over M paths grows as 5^(M T), so the plan is
*approximate* (labelled so in every report, :data:`MULTI_LABEL`): per-UAV coordinate descent over
per-UAV reward maps (:func:`coordinate_descent`, :func:`uav_reward_maps`), each UAV's map computed
with the others hovering where their current paths end, on a Monte Carlo grid of at least
:data:`MULTI_UAV_GRID_M`; the policy flies every UAV toward its planned position each slot.

**Cities** (``scenario.city``, ``scenario.buildings``): with ``channel.blockage`` every Monte
Carlo draw of the map tests the hops against the layout's buildings (a blocked hop Rayleigh with
the NLoS loss), so the plan holds the city's blockage; the legal cells exclude the footprints
(plus d_min) of the buildings at or above the UAV altitude. With ``scenario.resample_layout``
every environment plans on the city it drew at its reset (:func:`env_plans`, each plan cached).
The same maps, with line-of-sight co-phasing of the unblocked paths and constant lambdas
(:data:`PHASE_RULES`), plan the ``los_map`` baseline (``baselines/los_map.py``).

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
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch

from marl_aris.cache import DamagedEntry, cache_root, expect, load_entry
from marl_aris.config import Config, config_to_dict, load_config
from marl_aris.errors import UserError
from marl_aris.io import atomic_write_bytes
from marl_aris.physics.blockage import boxes_from_buildings, footprint_clearance2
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


PHASE_RULES = ("csi", "los_map")
"""how the ARIS co-phase in a reward map's cells: ``csi``, CSI-aware co-phasing toward the
nearest edge user (exhaustive search); ``los_map``, line-of-sight co-phasing of the unblocked
paths only, toward ``system.cophase_targets`` edge users, from positions and buildings (the
``los_map`` baseline, :meth:`~marl_aris.sim.BatchedSimulator.los_phases`)"""


def map_phases(sim: BatchedSimulator, rule: str):
    """The phase argument of a slot (:meth:`~marl_aris.sim.BatchedSimulator.finish`) under the
    map rule ``rule`` (:data:`PHASE_RULES`)."""
    if rule not in PHASE_RULES:
        raise ValueError(f"map phase rule {rule!r} is not one of {PHASE_RULES}")
    if rule == "csi":
        return sim.cophase
    J = sim.cfg.system.cophase_targets

    def los_map(channels):  # the hops' LoS states follow from the buildings, never from CSI
        blocked = None if channels.blocked_br is None else (channels.blocked_br, channels.blocked_ru)
        return sim.los_phases(channels.uav_xy, channels.link_geometry, J, blocked)

    return los_map


def reward_map(
    cfg: Config,
    xs: torch.Tensor,
    ys: torch.Tensor,
    seed: int,
    device: torch.device | str = "cpu",
    uav: int = 0,
    others_xy: torch.Tensor | None = None,
    layout: Layout | None = None,
    phases: str = "csi",
    lam: torch.Tensor | None = None,
) -> torch.Tensor:
    """Monte Carlo expected per-slot reward ``[Gy, Gx]`` of ARIS ``uav`` hovering at every grid
    cell, the other ARIS hovering at ``others_xy`` ``[M, 2]`` metres (row ``uav`` ignored; None:
    M = 1). One map per UAV is what the multi-UAV plan's coordinate descent optimises
    (:func:`uav_reward_maps`). With ``channel.blockage`` every draw tests the hops against the
    layout's buildings, so the map holds the city's blockage.

    Args:
        layout: the layout (its city) to map; None: ``cfg``'s.
        phases: the co-phasing in every cell (:data:`PHASE_RULES`): ``csi`` (exhaustive
            search) or ``los_map``.
        lam: ``[I]`` constant lambdas; None: the coarse-to-fine lambda search of every draw
            (NOMA).
    """
    mc = cfg.baseline.mc_samples
    gx, gy = torch.meshgrid(xs, ys, indexing="xy")
    cells = torch.stack([gx.flatten(), gy.flatten()], -1)  # [C, 2]
    per_chunk = max(ROWS_PER_CHUNK // mc, 1)
    if layout is not None and cfg.scenario.resample_layout:  # this layout, not a resampled one
        cfg = load_config(cfg, {"scenario.resample_layout": False})
    sim = BatchedSimulator(cfg, per_chunk * mc, device, seed=seed, prefetch=False, layout=layout)
    # common random numbers: every cell sees the same mc fading draws, so the map's
    # differences between cells come from geometry, not from sampling noise
    gen = generator(seed, sim.device)
    draws = torch.randn(mc, sim.noise.width, dtype=sim.cdtype, device=sim.device, generator=gen)

    def fast_search(gain, gain_int):  # coarse-to-fine: ~99.9% of the grid optimum, ~40x cheaper
        return sim.lambda_search(gain, gain_int, exact=False)

    theta = map_phases(sim, phases)
    if lam is not None:
        lam = lam.to(sim.dtype).to(sim.device).expand(sim.num_envs, -1)
    elif cfg.system.access == "noma":
        lam = fast_search
    if others_xy is None:
        others_xy = torch.zeros(sim.M, 2, dtype=torch.float64)
    fixed = others_xy.to(sim.dtype).to(sim.device)

    total = torch.empty(len(cells), dtype=torch.float64)
    for start in range(0, len(cells), per_chunk):
        chunk = cells[start : start + per_chunk]
        n = len(chunk)
        at = chunk.repeat_interleave(mc, 0).to(sim.dtype).to(sim.device)
        if n < per_chunk:  # pad the last chunk to the simulator's batch size
            at = torch.cat([at, at[:1].expand(sim.num_envs - len(at), -1)])
        uav_xy = fixed.expand(sim.num_envs, -1, -1).clone()
        uav_xy[:, uav] = at
        channels = sim.draw_channels(uav_xy, draws.repeat(per_chunk, 1))
        out = sim.finish(channels, theta, lam)
        total[start : start + n] = out.reward[: n * mc].view(n, mc).double().mean(1).cpu()
    sim.close()
    return total.view(len(ys), len(xs))


def uav_reward_maps(
    cfg: Config,
    layout: Layout,
    seed: int,
    uav_xy: torch.Tensor,
    uavs: list[int],
    device: torch.device | str = "cpu",
    phases: str = "csi",
    lam: torch.Tensor | None = None,
) -> list[UavGrid]:
    """The per-UAV reward maps on the move grid: for each UAV m of ``uavs``, the expected
    per-slot reward (:func:`reward_map` of ``layout``'s city, co-phasing ``phases``, lambdas
    ``lam``) of m hovering in each cell of its move grid (anchored at its start,
    :func:`uav_grid`) with every other UAV hovering at ``uav_xy [M, 2]`` metres; -inf on illegal
    cells. The Monte Carlo runs on a ``baseline.grid_m`` grid (at least
    :data:`MULTI_UAV_GRID_M` when M > 1) interpolated bilinearly onto the move grid."""
    M = layout.num_uavs
    g = cfg.baseline.grid_m if M == 1 else max(cfg.baseline.grid_m, MULTI_UAV_GRID_M)
    grids = []
    for m in uavs:
        grid = uav_grid(cfg, layout, m)
        start = layout.uav_start_xy[m]
        half, step = layout.area_m / 2.0, cfg.scenario.step_m
        if abs(g - step) < 1e-9:
            r = reward_map(cfg, grid.xs, grid.ys, seed, device, m, uav_xy, layout, phases, lam)
        else:
            cx, cy = _axis(start[0], half, g), _axis(start[1], half, g)
            coarse = reward_map(cfg, cx, cy, seed, device, m, uav_xy, layout, phases, lam)
            r = bilinear(coarse, cx, cy, grid.xs, grid.ys)
        grids.append(
            dataclasses.replace(
                grid, reward_map=torch.where(grid.legal, r, torch.tensor(float("-inf"), dtype=r.dtype))
            )
        )
    return grids


@dataclass
class UavGrid:
    """The move grid of one UAV (anchored at its start) and, once computed, its reward map.

    Attributes:
        xs, ys: ``[Gx]``, ``[Gy]`` metres. legal: ``[Gy, Gx]`` bool (:func:`legal_mask`).
        start_ij: (row, column) of the start cell.
        reward_map: ``[Gy, Gx]`` float64 (-inf where illegal), or None.
    """

    xs: torch.Tensor
    ys: torch.Tensor
    legal: torch.Tensor
    start_ij: tuple[int, int]
    reward_map: torch.Tensor | None = None


def uav_grid(cfg: Config, layout: Layout, m: int) -> UavGrid:
    """The move grid of UAV m: ``scenario.step_m`` spacing from its start, inside A."""
    start = layout.uav_start_xy[m]
    half, step = layout.area_m / 2.0, cfg.scenario.step_m
    xs, ys = _axis(start[0], half, step), _axis(start[1], half, step)
    start_ij = (int(torch.argmin((ys - start[1]).abs())), int(torch.argmin((xs - start[0]).abs())))
    return UavGrid(xs, ys, legal_mask(cfg, layout, xs, ys), start_ij)


def bilinear(
    coarse: torch.Tensor, cx: torch.Tensor, cy: torch.Tensor, xs: torch.Tensor, ys: torch.Tensor
) -> torch.Tensor:
    """``coarse [Gy', Gx']`` given on the axes (cx, cy), sampled bilinearly at the coordinates
    (xs, ys) -> ``[Gy, Gx]``; beyond the coarse grid's extent the edge value is held."""

    def normalised(at: torch.Tensor, axis: torch.Tensor) -> torch.Tensor:  # axis ends -> -1, +1
        span = axis[-1] - axis[0]
        return (at - axis[0]) / span * 2.0 - 1.0 if span > 0 else torch.zeros_like(at)

    gx, gy = torch.meshgrid(normalised(xs, cx), normalised(ys, cy), indexing="xy")
    where = torch.stack([gx, gy], -1).to(coarse.dtype)[None]  # [1, Gy, Gx, 2], (x, y) order
    return torch.nn.functional.grid_sample(
        coarse[None, None], where, mode="bilinear", padding_mode="border", align_corners=True
    )[0, 0]


def legal_mask(cfg: Config, layout, xs: torch.Tensor, ys: torch.Tensor) -> torch.Tensor:
    """``[Gy, Gx]`` bool: inside A, outside every forbidden disk and at least d_min from the
    footprint of every building at or above the UAV altitude (the cells a move may reach,
    :func:`~marl_aris.physics.mobility.apply_moves`)."""
    gx, gy = torch.meshgrid(xs, ys, indexing="xy")
    half = layout.area_m / 2.0
    d_min = cfg.scenario.forbidden_radius_m
    ok = (gx.abs() <= half + 1e-9) & (gy.abs() <= half + 1e-9)
    for ox, oy in layout.obstacles_xy:
        ok &= (gx - ox) ** 2 + (gy - oy) ** 2 >= d_min**2
    tall = layout.buildings[layout.buildings[:, 4] >= layout.uav_height_m]
    if len(tall):
        boxes = boxes_from_buildings(torch.as_tensor(tall, dtype=torch.float64))
        cells = torch.stack([gx.flatten(), gy.flatten()], -1)
        clear = (footprint_clearance2(cells[None], boxes[None])[0] >= d_min**2).all(-1)
        ok &= clear.view(ok.shape)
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
        cand = torch.stack([padded[1 + dy : 1 + dy + Gy, 1 + dx : 1 + dx + Gx] for dy, dx in offsets])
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


def plan_digest(
    cfg: Config, layout: Layout, seed: int, phases: str = "csi", lam: torch.Tensor | None = None
) -> str:
    """SHA-256 of what a plan is computed from: the layout's positions, the config sections that
    decide the reward (``scenario``, ``channel``, ``system``; ``baseline`` grid, samples and
    lambda grid), the Monte Carlo seed, the map's co-phasing and constant lambdas (``los_map``),
    :data:`CACHE_VERSION` and the code version."""
    d = config_to_dict(cfg)
    inputs = {k: d[k] for k in ("scenario", "channel", "system")}
    inputs["baseline"] = {k: d["baseline"][k] for k in ("lam_grid_step", "grid_m", "mc_samples")}
    inputs["layout"] = {
        k: (v.tolist() if isinstance(v, np.ndarray) else v) for k, v in dataclasses.asdict(layout).items()
    }
    inputs.update(seed=seed, version=CACHE_VERSION, code=_code_version())
    if phases != "csi" or lam is not None:
        inputs.update(phases=phases, lam=None if lam is None else lam.double().cpu().tolist())
    return hashlib.sha256(json.dumps(inputs, sort_keys=True).encode()).hexdigest()


def cache_path(digest: str) -> Path:
    """``$MARL_ARIS_CACHE/exhaustive/<digest>.pt`` (default ``~/.cache/marl_aris``)."""
    return cache_root() / "exhaustive" / f"{digest[:CACHE_KEY_CHARS]}.pt"


CACHE_KEY_CHARS = 20
"""hex digits of the digest in a cache file's name (the whole digest is stored inside)"""


def _checksum(key: str, body: dict) -> str:
    """SHA-256 keyed by ``key`` (the cache format and the plan's digest, what it was computed
    from; with several UAVs also the UAV's index), over every entry of the plan (name, dtype,
    shape and bytes of each tensor): a file edited consistently, with a checksum of its map
    alone recomputed, or moved under another digest, format or UAV no longer matches."""
    h = hashlib.sha256(f"{key}\0".encode())
    for key in sorted(body, key=str):
        value = body[key]
        h.update(f"{key}\0".encode())
        if isinstance(value, torch.Tensor):
            h.update(f"{value.dtype}{list(value.shape)}\0".encode())
            h.update(value.detach().cpu().contiguous().numpy().tobytes())
        else:
            h.update(f"{type(value).__name__}:{value!r}\0".encode())
    return h.hexdigest()


def _tensor(data: dict, key: str, dtype: torch.dtype, shape: tuple[int, ...]) -> torch.Tensor:
    value = data.get(key)
    expect(isinstance(value, torch.Tensor), f"{key} is not a tensor")
    expect(value.dtype == dtype, f"{key} is {value.dtype}, not {dtype}")
    expect(tuple(value.shape) == shape, f"{key} has shape {list(value.shape)}, not {list(shape)}")
    return value


def load_cached_plan(
    path: Path,
    digest: str,
    xs: torch.Tensor,
    ys: torch.Tensor,
    legal: torch.Tensor,
    start_ij: tuple[int, int],
    T: int,
    step_m: float,
) -> ExhaustivePlan:
    """Read a cached plan and check it against what this layout and config make of it.

    Checked: the file is a plan of this format computed from ``digest`` (layout, config, seed,
    code version); every entry has its dtype and shape; the grid axes are the layout's; the
    reward map is finite exactly on the legal cells (-inf elsewhere); the plan matches its
    checksum (keyed by format and digest, :func:`_checksum`);
    the moves lie in 0..4 and are the best path on the map (the dynamic programme is rerun,
    milliseconds next to the map's Monte Carlo); path and expected return follow from them.

    Raises:
        DamagedEntry: the first check that fails.
    """
    data = load_entry(path, CACHE_FORMAT, digest)
    return _check_plan(
        data.get("plan"),
        data.get("checksum"),
        f"{CACHE_FORMAT}\0{digest}",
        UavGrid(xs, ys, legal, start_ij),
        T,
        step_m,
    )


def _check_plan(body, checksum, key: str, grid: UavGrid, T: int, step_m: float) -> ExhaustivePlan:
    """One UAV's plan entries checked as :func:`load_cached_plan` says, on its grid, against its
    checksum keyed by ``key`` (:func:`_checksum`)."""
    xs, ys, legal, start_ij = grid.xs, grid.ys, grid.legal, grid.start_ij
    expect(isinstance(body, dict) and set(body) == PLAN_KEYS, "incomplete")
    Gy, Gx = len(ys), len(xs)
    expect(torch.equal(_tensor(body, "xs", torch.float64, (Gx,)), xs), "xs is not the layout's grid")
    expect(torch.equal(_tensor(body, "ys", torch.float64, (Gy,)), ys), "ys is not the layout's grid")
    r = _tensor(body, "reward_map", torch.float64, (Gy, Gx))
    expect(
        bool(torch.isfinite(r[legal]).all()) and bool((r[~legal] == -math.inf).all()),
        "reward_map is not finite exactly on the legal cells",
    )
    expect(checksum == _checksum(key, body), "the plan does not match its checksum")
    moves = _tensor(body, "moves", torch.int64, (T,))
    expect(bool(((moves >= 0) & (moves < len(MOVES))).all()), f"moves outside 0..{len(MOVES) - 1}")
    best, ret = best_path(r, start_ij, T)
    expect(torch.equal(moves, best), "moves are not the best path on the reward map")
    expect(
        torch.equal(_tensor(body, "path", torch.float64, (T, 2)), _path(xs, ys, start_ij, moves, step_m)),
        "path does not follow the moves",
    )
    value = body["expected_return"]
    expect(
        isinstance(value, float) and math.isfinite(value) and value == ret,
        "expected_return is not the map's sum along the path",
    )
    return ExhaustivePlan(**body)


CACHE_FORMAT = "marl_aris.exhaustive_plan.v4"
"""``format`` entry of a cache file: ``{"format", "digest", "checksum", "plan"}``"""
PLAN_KEYS = {f.name for f in dataclasses.fields(ExhaustivePlan)}


def _path(
    xs: torch.Tensor, ys: torch.Tensor, start_ij: tuple[int, int], moves: torch.Tensor, step_m: float
) -> torch.Tensor:
    """``[T, 2]`` metres, the position after each move from the start cell."""
    start = torch.stack([xs[start_ij[1]], ys[start_ij[0]]])
    return start + (torch.tensor(MOVES, dtype=torch.float64)[moves] * step_m).cumsum(0)


def _store(path: Path, digest: str, result: ExhaustivePlan | MultiUavPlan) -> None:
    """Write the plan to the cache; a cache that cannot be written is no cache, not a failure."""
    buf = io.BytesIO()
    if isinstance(result, MultiUavPlan):
        plans = [dict(p.__dict__) for p in result.plans]
        data = {
            "format": MULTI_CACHE_FORMAT,
            "digest": digest,
            "checksums": [_checksum(_multi_key(digest, m), b) for m, b in enumerate(plans)],
            "plans": plans,
            "hover_xy": result.hover_xy,
            "rounds": result.rounds,
        }
    else:
        body = dict(result.__dict__)
        data = {
            "format": CACHE_FORMAT,
            "digest": digest,
            "checksum": _checksum(f"{CACHE_FORMAT}\0{digest}", body),
            "plan": body,
        }
    torch.save(data, buf)
    try:
        atomic_write_bytes(path, buf.getvalue())
    except OSError as exc:
        log.warning(
            "exhaustive search: cannot write the plan cache %s (%s); running without it",
            exc.filename or path,
            exc.strerror or exc,
        )


def plan(
    cfg: Config,
    seed: int = 0,
    device: torch.device | str = "cpu",
    cache: bool = True,
    layout: Layout | None = None,
    phases: str = "csi",
    lam: torch.Tensor | None = None,
) -> ExhaustivePlan | MultiUavPlan:
    """Compute (or load from the cache) the exhaustive-search plan for ``cfg``'s layout, or
    for ``layout`` (one environment's, with ``resample_layout``), with M > 1 UAVs the
    approximate :class:`MultiUavPlan`; its maps co-phase by ``phases`` with lambdas ``lam``
    (:func:`reward_map`: exhaustive search's CSI rule by default, the ``los_map`` baseline's
    otherwise).

    A cache file is used only when :func:`load_cached_plan` accepts it; a stale or damaged one
    is recomputed and replaced (one warning line on stderr says why), and a cache folder that
    cannot be written leaves the plan uncached."""
    if layout is None and cfg.scenario.resample_layout:
        raise UserError("exhaustive search needs a fixed layout (scenario.resample_layout: false)")
    cfg = load_config(cfg, {"agents.phase_mode": "learned", "agents.trajectory": "learned"})
    layout = build_layout(cfg.scenario) if layout is None else layout
    step, T = cfg.scenario.step_m, cfg.scenario.slots
    digest = plan_digest(cfg, layout, seed, phases, lam)
    path = cache_path(digest)
    grids = [uav_grid(cfg, layout, m) for m in range(layout.num_uavs)]
    if cache and path.exists():
        try:
            if len(grids) > 1:
                return load_cached_multi_plan(path, digest, grids, T, step)
            g = grids[0]
            return load_cached_plan(path, digest, g.xs, g.ys, g.legal, g.start_ij, T, step)
        except DamagedEntry as exc:
            log.warning("exhaustive search: ignoring the cached plan %s (%s); recomputing it", path, exc)
    if len(grids) > 1:
        result = coordinate_descent(cfg, layout, seed, device, phases, lam)
    else:
        start_xy = torch.as_tensor(layout.uav_start_xy, dtype=torch.float64)
        g = uav_reward_maps(cfg, layout, seed, start_xy, [0], device, phases, lam)[0]
        moves, ret = best_path(g.reward_map, g.start_ij, T)
        result = ExhaustivePlan(
            g.xs, g.ys, g.reward_map, moves, _path(g.xs, g.ys, g.start_ij, moves, step), ret
        )
    if cache:
        _store(path, digest, result)
    return result


MULTI_UAV_GRID_M = 5.0
"""metres: the coarsest spacing of the Monte Carlo grid of the per-UAV maps with M > 1 (each
round of the coordinate descent computes M maps; 25x fewer cells than a 1 m grid), interpolated
bilinearly onto the move grid"""
MULTI_UAV_ROUNDS = 2
"""rounds of the coordinate descent over the UAVs (at most 2 M reward maps)"""
MULTI_LABEL = "approximate: per-UAV coordinate descent"
"""what exhaustive search is with M > 1 UAVs (see :func:`coordinate_descent`)"""
MULTI_CACHE_FORMAT = "marl_aris.exhaustive_multi_plan.v1"
"""``format`` entry of a multi-UAV cache file: ``{"format", "digest", "checksums", "plans",
"hover_xy", "rounds"}``"""


def _multi_key(digest: str, m: int) -> str:
    """The checksum key of UAV m's plan in a multi-UAV cache file."""
    return f"{MULTI_CACHE_FORMAT}\0{digest}\0{m}"


@dataclass
class MultiUavPlan:
    """The approximate exhaustive-search plan of M > 1 UAVs (:func:`coordinate_descent`).

    Attributes:
        plans: one :class:`ExhaustivePlan` per UAV: its grid, its last reward map (the others
            hovering at ``hover_xy``, as they were when it was computed), its best path on it.
        hover_xy: ``[M, 2]`` metres, where each UAV's path ends.
        rounds: rounds of coordinate descent run.
    """

    plans: list[ExhaustivePlan]
    hover_xy: torch.Tensor
    rounds: int

    @property
    def path(self) -> torch.Tensor:
        """``[T, M, 2]`` metres, every UAV's position after each slot's move."""
        return torch.stack([p.path for p in self.plans], 1)

    @property
    def expected_return(self) -> float:
        """The last map's sum along its path: the expected episode reward of the last UAV's
        path with the others hovering where their paths end (an approximation)."""
        return self.plans[-1].expected_return


def coordinate_descent(
    cfg: Config,
    layout: Layout,
    seed: int,
    device: torch.device | str = "cpu",
    phases: str = "csi",
    lam: torch.Tensor | None = None,
) -> MultiUavPlan:
    """Per-UAV coordinate descent over the per-UAV reward maps (approximate, M > 1).

    A joint search over M paths grows as 5^(M T); instead, UAV by UAV, the reward map of that
    UAV with every other one hovering where its current path ends (at its start before it has a
    path; :func:`uav_reward_maps`), and the best T-slot path on it (:func:`best_path`); rounds
    repeat until no path changes (at most :data:`MULTI_UAV_ROUNDS`). The others' transit and
    the separation between UAVs are not modelled by the maps (the policy flies toward each
    planned position with legal moves), so this is an approximate reference, not an optimum.
    ``phases`` and ``lam``: the maps' co-phasing and lambdas (:func:`reward_map`).
    """
    M, T, step = layout.num_uavs, cfg.scenario.slots, cfg.scenario.step_m
    hover = torch.as_tensor(layout.uav_start_xy, dtype=torch.float64).clone()
    plans: list[ExhaustivePlan | None] = [None] * M
    rounds = 0
    for rounds in range(1, MULTI_UAV_ROUNDS + 1):
        changed = False
        for m in range(M):
            g = uav_reward_maps(cfg, layout, seed, hover, [m], device, phases, lam)[0]
            moves, ret = best_path(g.reward_map, g.start_ij, T)
            changed |= plans[m] is None or not torch.equal(plans[m].moves, moves)
            plans[m] = ExhaustivePlan(
                g.xs, g.ys, g.reward_map, moves, _path(g.xs, g.ys, g.start_ij, moves, step), ret
            )
            hover[m] = plans[m].path[-1]
            what = "exhaustive search" if phases == "csi" else phases
            log.info("%s (M = %d): round %d, UAV %d: expected return %.1f", what, M, rounds, m, ret)
        if not changed:
            break
    return MultiUavPlan(plans, hover, rounds)


def load_cached_multi_plan(
    path: Path, digest: str, grids: list[UavGrid], T: int, step_m: float
) -> MultiUavPlan:
    """Read a cached :class:`MultiUavPlan` and check every UAV's plan as
    :func:`load_cached_plan` does (on its own grid), and that ``hover_xy`` is where the paths
    end.

    Raises:
        DamagedEntry: the first check that fails.
    """
    data = load_entry(path, MULTI_CACHE_FORMAT, digest)
    bodies, sums = data.get("plans"), data.get("checksums")
    M = len(grids)
    expect(
        isinstance(bodies, list) and isinstance(sums, list) and len(bodies) == len(sums) == M,
        f"not one plan per UAV ({M})",
    )
    plans = [
        _check_plan(b, c, _multi_key(digest, m), g, T, step_m)
        for m, (b, c, g) in enumerate(zip(bodies, sums, grids))
    ]
    hover = _tensor(data, "hover_xy", torch.float64, (M, 2))
    expect(
        torch.equal(hover, torch.stack([p.path[-1] for p in plans])), "hover_xy is not where the paths end"
    )
    rounds = data.get("rounds")
    expect(isinstance(rounds, int) and 1 <= rounds <= MULTI_UAV_ROUNDS, "rounds out of range")
    return MultiUavPlan(plans, hover, rounds)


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
        self.eval = BatchedSimulator(
            cfg,
            sim.num_envs * self.candidates * self.mc,
            sim.device,
            seed=seed,
            prefetch=False,
            layout=sim.layout,
        )
        self.gen = generator(seed, sim.device)

    def moves(self) -> torch.Tensor:
        """``[N, 1]`` long: the best legal move of every environment this slot."""
        sim, ev, C, mc = self.sim, self.eval, self.candidates, self.mc
        N = sim.num_envs
        move = torch.arange(C, device=sim.device).expand(N, C)
        pos = sim.uav_xy.expand(N, C, 2).reshape(N * C, 1, 2)
        sc = sim.cfg.scenario
        new, bad = apply_moves(
            pos,
            move.reshape(N * C, 1),
            sc.step_m,
            sim.half_area_m,
            sim.obstacles_xy.repeat_interleave(C, 0),
            sc.forbidden_radius_m,
            sc.uav_separation_m,
            sim.no_fly.repeat_interleave(C, 0),
        )
        ev.place_users(sim.user_xy.repeat_interleave(C * mc, 0))
        draws = torch.randn(mc, ev.noise.width, dtype=ev.cdtype, device=ev.device, generator=self.gen)
        channels = ev.draw_channels(new.repeat_interleave(mc, 0), draws.repeat(N * C, 1))

        def fast_search(gain, gain_int):
            return ev.lambda_search(gain, gain_int, exact=False)

        lam = fast_search if sim.cfg.system.access == "noma" else None
        reward = ev.finish(channels, ev.cophase, lam).reward.view(N, C, mc).double().mean(-1)
        reward = reward.masked_fill(bad.view(N, C), float("-inf"))
        return reward.argmax(-1, keepdim=True)


def env_plans(
    sim: BatchedSimulator, seed: int, phases: str = "csi", lam: torch.Tensor | None = None
) -> list[ExhaustivePlan | MultiUavPlan]:
    """The plans of ``sim``'s episodes (:func:`plan`, each cached): one for a fixed layout; with
    ``scenario.resample_layout`` one per environment, on the city that environment drew at its
    last reset (:attr:`~marl_aris.sim.BatchedSimulator.env_layouts`)."""
    if not sim.cfg.scenario.resample_layout:
        return [plan(sim.cfg, seed, sim.device, phases=phases, lam=lam)]
    return [plan(sim.cfg, seed, sim.device, layout=lay, phases=phases, lam=lam) for lay in sim.env_layouts]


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
                raise UserError(
                    "exhaustive search supports scenario.num_uavs = 1 and a fixed "
                    f"layout (got {sim.M} UAVs, resample_layout "
                    f"{sim.cfg.scenario.resample_layout})"
                )
            self.greedy = GreedyPlanner(sim, self.plan_seed)
            self.variant = MOBILE_LABEL
            return
        self.plans = env_plans(sim, self.plan_seed)
        self.plan = self.plans[0]  # a fixed layout's plan (the first environment's when resampled)
        self.multi = sim.M > 1
        self.variant = MULTI_LABEL if self.multi else None
        if self.multi:  # [T, P, M, 2], P = 1 plan or one per environment
            self.path = torch.stack([p.path for p in self.plans], 1).to(sim.dtype).to(sim.device)
        else:  # [T, P]
            self.moves = torch.stack([p.moves for p in self.plans], 1).to(sim.device)

    def act(self, sim: BatchedSimulator) -> Action:
        lam = sim.lambda_search if sim.cfg.system.access == "noma" else None
        if self.greedy is not None:
            return Action(self.greedy.moves(), sim.cophase, lam)
        t = int(sim.t[0])  # every environment of a batch runs in lockstep
        if self.multi:  # toward each planned position (a cancelled move is caught up)
            target = self.path[t].expand(sim.num_envs, -1, -1)
            return Action(sim.moves_toward(target), sim.cophase, lam)
        move = self.moves[t].view(-1, 1).expand(sim.num_envs, 1)
        return Action(move.contiguous(), sim.cophase, lam)
