"""The channels of one slot, as the simulator draws them and CSI-aware methods read them."""

from __future__ import annotations

from dataclasses import dataclass

import torch


@dataclass
class SlotChannels:
    """The channels of one slot (CSI), for N environments.

    ``h = scale * g`` for the RIS links; the tensors of a slot are fresh, never overwritten later.
    A channel estimate (imperfect CSI) holds the cascaded channels instead of the two hops:
    ``g_br``, ``scale_br``, ``g_ru``, ``scale_ru`` are None and ``cascaded`` is set.

    Attributes:
        uav_xy: ``[N, M, 2]`` float, ARIS positions of the slot (metres).
        h_direct: ``[N, I, U]`` complex, direct BS -> user channels (0 where blocked).
        g_br: ``[N, I, M, K]`` complex, normalised BS -> ARIS channels (None without RIS).
        scale_br: ``[N, I, M]`` float, their scales sqrt(rho0 d^-alpha / (1 + kappa)).
        g_ru: ``[N, M, U, K]`` complex, normalised ARIS -> user channels (None without RIS).
        scale_ru: ``[N, M, U]`` float, their scales.
        uniform_phase: ``[N, M, K]`` float, this slot's uniform phases (``phase_mode: random``).
        cascaded: ``[N, M, I, U, K]`` complex, cascaded channels (estimates only, see above).
        link_geometry: ``(sin_w, d)``, each ``[N, M, I + U]``: the sine of the angle and the 3-D
            distance (metres) from every ARIS to every BS, then every user, at ``uav_xy``
            (:func:`~marl_aris.physics.fading.ris_link_geometry`; None without RIS). Positions
            only, no CSI: :meth:`BatchedSimulator.los_phases` reuses it.
        estimate: the slot's channel estimate (``channel.csi_nmse_db``), None with perfect CSI.
        blocked_br: ``[N, I, M]`` bool, BS -> ARIS hops blocked by a building this slot
            (``channel.blockage``; None without it or without RIS).
        blocked_ru: ``[N, M, U]`` bool, ARIS -> user hops blocked this slot (likewise).
    """

    uav_xy: torch.Tensor
    h_direct: torch.Tensor
    g_br: torch.Tensor | None
    scale_br: torch.Tensor | None
    g_ru: torch.Tensor | None
    scale_ru: torch.Tensor | None
    uniform_phase: torch.Tensor | None = None
    cascaded: torch.Tensor | None = None
    link_geometry: tuple[torch.Tensor, torch.Tensor] | None = None
    estimate: SlotChannels | None = None
    blocked_br: torch.Tensor | None = None
    blocked_ru: torch.Tensor | None = None

    def csi(self) -> SlotChannels:
        """What CSI-aware methods see: the estimate with imperfect CSI, else these channels."""
        return self if self.estimate is None else self.estimate
