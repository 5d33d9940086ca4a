"""Line-of-sight blockage of straight radio paths by buildings, and the NLoS excess loss.

A building is an axis-aligned box: its footprint ``[x0, x1] x [y0, y1]`` on the ground and its
height ``h``, ``z in [0, h]``. A link between two points is *blocked* when the straight segment
between them passes through the interior of a box. The test is the slab method (Kay & Kajiya,
"Ray tracing complex scenes", SIGGRAPH 1986; Williams et al., "An efficient and robust ray-box
intersection algorithm", J. Graphics Tools 10(1), 2005): the segment ``p(t) = p0 + t (p1 - p0)``,
``t in [0, 1]``, lies inside the slab ``lo_a <= p_a <= hi_a`` of axis a for t in one interval;
it meets the box where the three intervals and [0, 1] overlap,

.. math::

    t_{in} = \\max\\big(0, \\max_a \\min(t^{lo}_a, t^{hi}_a)\\big),\\quad
    t_{out} = \\min\\big(1, \\min_a \\max(t^{lo}_a, t^{hi}_a)\\big),\\quad
    \\text{blocked} \\iff t_{in} < t_{out},

with ``t^lo_a = (lo_a - p0_a) / (p1_a - p0_a)`` (and likewise ``hi``). The inequality is strict,
so a segment that only grazes a face, an edge or a corner (a street-level user beside a wall, a
path over a roof) is not blocked. An axis along which the segment does not move (``p1_a = p0_a``)
contributes ``(-inf, inf)`` when ``p0_a`` lies strictly inside the slab and an empty interval
otherwise.

A blocked hop loses its line-of-sight component and takes the environment's NLoS excess loss
eta_NLoS in dB on top of the free-space-like path loss, the air-to-ground model of Al-Hourani,
Kandeepan and Lardner, "Optimal LAP altitude for maximum coverage", IEEE Wireless Commun. Lett.
3(6), 2014 (Table I: eta_NLoS = 21, 20, 23, 34 dB for suburban, urban, dense urban and high-rise
urban; :data:`NLOS_EXCESS_DB`).
"""

from __future__ import annotations

import torch

NLOS_EXCESS_DB = {"suburban": 21.0, "urban": 20.0, "dense_urban": 23.0, "highrise_urban": 34.0}
"""eta_NLoS in dB, the mean excess loss of a non-line-of-sight air-to-ground link per environment
(Al-Hourani et al., IEEE WCL 2014, Table I)"""


def boxes_from_buildings(buildings: torch.Tensor) -> torch.Tensor:
    """Boxes ``[..., B, 6]`` (x0, y0, 0, x1, y1, h) from buildings ``[..., B, 5]`` given as
    (centre x, centre y, width along x, depth along y, height), metres."""
    cx, cy, w, d, h = buildings.unbind(-1)
    zero = torch.zeros_like(h)
    return torch.stack([cx - w / 2, cy - d / 2, zero, cx + w / 2, cy + d / 2, h], -1)


PAD_XY_M = 1e9
"""where padding boxes stand, metres: far from every area, so that they are never near a UAV"""


def pad_boxes(boxes: torch.Tensor, count: int) -> torch.Tensor:
    """``boxes [B, 6]`` padded to ``[count, 6]`` with zero-volume boxes at ``(PAD_XY_M,
    PAD_XY_M)``, which never block a segment (the slab test is strict) and are never near a
    point: one padded size serves environments whose cities hold different numbers of buildings."""
    pad = boxes.new_tensor([PAD_XY_M, PAD_XY_M, 0.0, PAD_XY_M, PAD_XY_M, 0.0])
    return torch.cat([boxes, pad.expand(count - boxes.shape[0], 6)], 0)


STILL_EPS = 1e-30
"""direction component that stands in for 0 along an axis the segment does not move along: its
slab times are then +-1e30 times the offsets, i.e. the whole line or nothing"""


def segments_blocked(p0: torch.Tensor, p1: torch.Tensor, boxes: torch.Tensor) -> torch.Tensor:
    """Which segments ``p0 -> p1`` pass through the interior of any box (slab method, above).

    Written axis by axis on ``[N, S, B]`` tensors (no reductions over the 3 axes, which are slow
    on the CPU), with the per-segment ``inv = 1 / (p1 - p0)``: ``t = (lo - p0) * inv``. Along an
    axis the segment does not move along, ``p1 - p0`` is replaced by :data:`STILL_EPS`, which
    gives the whole line when ``p0`` lies strictly inside the slab, nothing when it lies outside,
    and an empty interval when it lies exactly on a face (``lo - p0 = 0``; a grazing path).

    Args:
        p0: ``[N, S, 3]`` float, first end of every segment (metres).
        p1: ``[N, S, 3]`` float, second end.
        boxes: ``[N, B, 6]`` float, (x0, y0, z0, x1, y1, z1) of every box of each environment
            (:func:`boxes_from_buildings`), standing on the ground (z0 = 0, which the test
            assumes); a box of zero volume (:func:`pad_boxes`) never blocks.

    Returns:
        ``[N, S]`` bool, True where the segment is blocked by at least one box.
    """
    d = p1 - p0
    d = torch.where(d == 0, torch.full_like(d, STILL_EPS), d)
    inv = d.reciprocal().unsqueeze(2)  # [N, S, 1, 3]
    o = p0.unsqueeze(2)
    bounds = boxes.transpose(1, 2).contiguous().unsqueeze(1)  # [N, 1, 6, B], one row per bound
    shape = (*p0.shape[:2], boxes.shape[1])  # [N, S, B]: five buffers, reused on every axis
    t_in, t_out, t1, t2, t3 = (p0.new_empty(shape) for _ in range(5))
    for a in range(3):
        inv_a, o_a = inv[..., a], o[..., a]  # [N, S, 1]
        if a == 2:  # every box stands on the ground, z0 = 0: one time per segment
            lo_t = -o_a * inv_a  # [N, S, 1]
        else:
            lo_t = torch.sub(bounds[:, :, a], o_a, out=t1).mul_(inv_a)
        hi_t = torch.sub(bounds[:, :, a + 3], o_a, out=t2).mul_(inv_a)
        if a == 0:
            torch.minimum(lo_t, hi_t, out=t_in).clamp_min_(0.0)
            torch.maximum(lo_t, hi_t, out=t_out).clamp_max_(1.0)
        else:
            far = torch.maximum(lo_t, hi_t, out=t3)
            near = torch.minimum(lo_t, hi_t, out=t2)
            torch.maximum(t_in, near, out=t_in)
            torch.minimum(t_out, far, out=t_out)
    return (t_in < t_out).any(-1)


def footprint_clearance2(xy: torch.Tensor, boxes: torch.Tensor) -> torch.Tensor:
    """Squared horizontal distance from points to building footprints (0 inside one).

    Args:
        xy: ``[N, P, 2]`` float, points (metres).
        boxes: ``[N, B, 6]`` float (:func:`boxes_from_buildings`).

    Returns:
        ``[N, P, B]`` m^2.
    """
    p = xy.unsqueeze(2)  # [N, P, 1, 2]
    lo = boxes[..., 0:2].unsqueeze(1)  # [N, 1, B, 2]
    hi = boxes[..., 3:5].unsqueeze(1)
    gap = (lo - p).clamp_min(0.0) + (p - hi).clamp_min(0.0)  # per axis, 0 inside the slab
    return gap.square().sum(-1)
