"""How recordings look: colours, display radii and the rate colour map (display only).

Nothing here changes the simulation. Colours are RGB ``uint8`` triples from the Tango palette
(http://tango.freedesktop.org/Tango_Icon_Theme_Guidelines, public domain); radii are in metres,
the unit of the 3-D scene, and are chosen to stay visible in a 150 m area.
"""

from __future__ import annotations

import numpy as np

# ---------------------------------------------------------------------------------------------
# colours (Tango palette)
# ---------------------------------------------------------------------------------------------

AREA_COLOR = (186, 189, 182)
"""outline of the area A (Tango aluminium 2)"""
BS_COLOR = (52, 101, 164)
"""base stations and their masts (sky blue 2)"""
CELL_COLOR = (114, 159, 207)
"""cell disks (sky blue 1)"""
CENTER_USER_COLOR = (78, 154, 6)
"""cell-centre users c<i> (chameleon 3)"""
EDGE_USER_COLOR = (245, 121, 0)
"""CoMP edge users f<f> (orange 2)"""
OBSTACLE_COLOR = (136, 138, 133)
"""obstacle bodies (aluminium 4)"""
FORBIDDEN_COLOR = (204, 0, 0)
"""forbidden disks around obstacles (scarlet red 2)"""
UAV_COLOR = (117, 80, 123)
"""ARIS positions (plum 2)"""
UAV_VIOLATION_COLOR = (239, 41, 41)
"""an ARIS whose move was cancelled in this slot, xi_m = 1 (scarlet red 1)"""
TRAIL_COLOR = (173, 127, 168)
"""ARIS trajectory trail (plum 1)"""
BUILDING_COLOR = (211, 215, 207)
"""buildings below the flight altitude (aluminium 1)"""
NO_FLY_BUILDING_COLOR = (85, 87, 83)
"""buildings at or above the flight altitude, which the UAVs must fly around (aluminium 5)"""
BLOCKED_COLOR = (46, 52, 54)
"""a RIS hop blocked by a building in this slot (aluminium 6)"""

RATE_COLOR_STOPS = np.array([(204, 0, 0), (237, 212, 0), (78, 154, 6)], dtype=np.float64)
"""``[3, 3]`` link colours at rate 0, half of full scale and full scale: red, yellow, green"""
RATE_COLOR_FULL_SCALE_BPS_HZ = 10.0
"""rate (bps/Hz) drawn full green; per-user rates of the paper config at 20 dBm lie mostly in
0-10 bps/Hz (closed-form baseline, ``configs/paper.yaml``)"""

# ---------------------------------------------------------------------------------------------
# sizes (metres, display only)
# ---------------------------------------------------------------------------------------------

BS_RADIUS_M = 1.5
"""radius of a BS marker"""
USER_RADIUS_M = 1.2
"""radius of a user marker"""
UAV_RADIUS_M = 2.0
"""radius of an ARIS marker"""
OBSTACLE_RADIUS_M = 3.0
"""radius of an obstacle's drawn body (the paper gives obstacles no size; the forbidden disk of
radius d_min is what constrains the UAV)"""
OUTLINE_RADIUS_M = 0.2
"""line radius of the area outline, masts, cell disks and forbidden disks"""
LINK_RADIUS_M = 0.15
"""line radius of a BS -> ARIS -> user link"""
BLOCKED_RADIUS_M = 0.4
"""line radius of a blocked hop (drawn over the link, thicker, so that it hides it)"""
TRAIL_RADIUS_M = 0.3
"""line radius of the trajectory trail"""
CIRCLE_SEGMENTS = 64
"""segments of a drawn circle (cell and forbidden disks)"""


def rate_colors(rate_bps_hz: np.ndarray) -> np.ndarray:
    """Colours of links carrying ``rate_bps_hz``: red at 0, yellow at half, green at full scale.

    Args:
        rate_bps_hz: ``[...]`` rates in bps/Hz (values above full scale are drawn full green).

    Returns:
        ``[..., 3]`` uint8 RGB, linear between the :data:`RATE_COLOR_STOPS`.
    """
    x = np.clip(np.asarray(rate_bps_hz, dtype=np.float64) / RATE_COLOR_FULL_SCALE_BPS_HZ, 0.0, 1.0)
    pos = x * (len(RATE_COLOR_STOPS) - 1)
    lo = np.minimum(pos.astype(np.int64), len(RATE_COLOR_STOPS) - 2)
    w = (pos - lo)[..., None]
    rgb = (1.0 - w) * RATE_COLOR_STOPS[lo] + w * RATE_COLOR_STOPS[lo + 1]
    return np.rint(rgb).astype(np.uint8)


# ---------------------------------------------------------------------------------------------
# top-down RGB frames (render_mode="rgb_array", marl_aris.record.frame), pixels
# ---------------------------------------------------------------------------------------------

FRAME_SIZE_PX = 512
"""side of a square frame (a multiple of 16, the macro block of the usual video codecs, so
``RecordVideo`` and BenchMARL's video logging take it unresized)"""
FRAME_MARGIN_PX = 16
"""blank border around the area A"""
FRAME_BACKGROUND = (255, 255, 255)
"""outside the area A"""
FRAME_AREA_FILL = (238, 238, 236)
"""inside the area A (Tango aluminium 1)"""
FRAME_FPS = 20
"""playback speed of frame videos, slots per second (``metadata["render_fps"]``; display only,
as BenchMARL's own video logging)"""
BS_MARKER_PX = 5
"""half side of a BS's square marker"""
USER_MARKER_PX = 3
"""radius of a user's marker"""
UAV_MARKER_PX = 6
"""radius of an ARIS's marker"""
OBSTACLE_MIN_PX = 2
"""smallest drawn radius of an obstacle body (:data:`OBSTACLE_RADIUS_M` to scale otherwise)"""
PROGRESS_BAR_PX = 4
"""height of the slot progress bar t/T along the bottom edge"""
