"""Pre-simulation of the proposals through the shared two-stage controller (LQR tracker + kinematic bicycle).

PDM's ``PDMSimulator`` is a batched copy of nuPlan's controller; LiloDriver has one implementation,
:func:`lilo_common.control.simulate_tracking`, used by the closed-loop simulator as well, so the planner
scores exactly the motion the simulator will produce.
"""

from __future__ import annotations

import numpy as np

from lilo_common.control import simulate_tracking
from lilo_common.state import EgoState


def simulate_proposals(ego: EgoState, poses: np.ndarray) -> np.ndarray:
    """(P, T, 11) simulated states of proposals with rear-axle poses (P, T, 3), index 0 being now."""
    initial = np.broadcast_to(ego.to_array(), (poses.shape[0], 11))
    return simulate_tracking(initial, poses, poses.shape[1] - 1)
