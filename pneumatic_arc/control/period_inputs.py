"""What one control period hands every controller: one vector, one slot a quantity.

The in-process loop, the nodes and the replay fill the same vector (measured readings, the
estimates, both references) and every controller's compiled step reads the slots it needs, so
the step's signature is the same for all of them (:mod:`pneumatic_arc.control.registry`). A
slot a period does not have (no motion reference, no chamber A estimate) holds NaN.
"""

from __future__ import annotations

import numpy as np

# measured, as the rig's sample has them
P_A_M, P_B_M, P_S_M, X_M, V_M = range(5)
# the Kalman filters' estimates
P_B, DP_B, P_S, P_A, DP_A, X, V, A = range(5, 13)
# chamber B's pressure reference: p_bd, dp_bd/dt, and dp_bd/dt at the feed-forward's lead
P_D, DP_D, DP_FF = range(13, 16)
# the motion reference: x_d, v_d, a_d, jerk; a valve A voltage of a table (NaN if none); active (1) or not (0)
X_D, V_D, A_D, J_D, U_A_D, MOTION_ACTIVE = range(16, 22)
N_INPUTS = 22
NAMES = ('p_a_measured_pa', 'p_b_measured_pa', 'p_s_measured_pa', 'x_measured_m', 'v_measured_m_per_s',
         'p_b_estimate_pa', 'dp_b_estimate_pa_per_s', 'p_s_estimate_pa', 'p_a_estimate_pa', 'dp_a_estimate_pa_per_s',
         'x_estimate_m', 'v_estimate_m_per_s', 'a_estimate_m_per_s2', 'p_b_desired_pa', 'dp_b_desired_pa_per_s',
         'dp_b_feedforward_pa_per_s', 'x_desired_m', 'v_desired_m_per_s', 'a_desired_m_per_s2',
         'j_desired_m_per_s3', 'u_a_desired_v', 'motion_active')
"""Each slot's name (the run table's column where it has one)."""


def empty() -> np.ndarray:
    """A period's input vector, NaN throughout."""
    return np.full(N_INPUTS, np.nan)
