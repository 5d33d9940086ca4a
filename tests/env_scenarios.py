"""Config overrides shared by the environment tests."""

SHORT = {"scenario.slots": 10, "scenario.ris_elements": 16}
"""short episodes and a small RIS keep the tests fast (the API does not depend on either)"""

SCALE_OUT = {
    "scenario.layout": "explicit",
    "scenario.num_cells": 5,
    "scenario.num_uavs": 2,
    "scenario.bs_positions": [[-50, -40], [10, -40], [-50, 40], [10, 40], [60, -50]],
    "scenario.center_users": [[-45, -35], [15, -45], [-55, 45], [5, 35], [55, -45]],
    "scenario.edge_users": [[-20, -5], [-20, 72]],
    "scenario.clusters": [[0, 1], [2, 3]],
    "scenario.obstacles": [[40, 0], [-20, 20], [60, 60]],
    "scenario.uav_start": [[-20, -20], [30, 30]],
}
"""an explicit scale-out layout: I = 5 (BS 4 unclustered), F = 2, M = 2, O = 3"""
