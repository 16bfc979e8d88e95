"""nuPlan's two-stage ego controller (LQR tracker + kinematic bicycle), batched over trajectories.

The closed-loop simulator drives the ego with it (batch 1, one step per tick) and PDM-Closed pre-simulates
its proposals with it (batch 15, 40 steps), so both see exactly the same vehicle response.
"""

from lilo_common.control.bicycle import BicycleParams, propagate_state
from lilo_common.control.lqr import LQRParams, fit_reference_profiles, lqr_commands
from lilo_common.control.two_stage import simulate_tracking

__all__ = [
    'BicycleParams',
    'LQRParams',
    'fit_reference_profiles',
    'lqr_commands',
    'propagate_state',
    'simulate_tracking',
]
