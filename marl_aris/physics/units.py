"""Decibel conversions and the transmit SNR rho (paper Sec. II-C, Sec. IV-A)."""

from __future__ import annotations

import math


def db_to_linear(value_db: float) -> float:
    """10^(x/10): a power ratio in dB as a linear factor."""
    return 10.0 ** (value_db / 10.0)


def noise_power_dbm(noise_psd_dbm_hz: float, bandwidth_hz: float) -> float:
    """sigma^2 = N_0 + 10 log10(BW) in dBm (paper Sec. IV-A: -174 dBm/Hz + 10 log10(BW))."""
    return noise_psd_dbm_hz + 10.0 * math.log10(bandwidth_hz)


def transmit_snr(tx_power_dbm: float, noise_dbm: float) -> float:
    """rho = P_t / sigma^2, linear (paper eq. 5)."""
    return db_to_linear(tx_power_dbm - noise_dbm)
