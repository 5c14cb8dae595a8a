"""The dissertation's data in one place: Tables 3-6 and the controller gains of chapters 4-5.

Everything that restates a printed number of the dissertation reads it from here
(the shipped ``thesis.toml`` scenario is the one other transcription, checked against
this module by a test). Values are as printed; where a printed value is inconsistent, the
review stage (``make review``) says so with evidence, it is not corrected here.
"""

from __future__ import annotations

#: Table 3: robot parameters (m kg, I kg m^2, b m, d m, r m)
TABLE3 = {"m": 11.0, "I": 0.4136, "b": 0.1, "d": 0.04, "r": 0.025}

#: Table 4: the leader's rest-to-rest task, poses [x (m), y (m), theta (rad)], T (s)
TABLE4 = {"start": (0.0, 0.0, 0.0), "goal": (1.5, 0.5, 0.0), "duration": 15.0}

#: Table 5: follower formation geometry (l m, phi rad) and start poses
TABLE5 = {
    "follower1": {"l": 0.52, "phi": 0.2276, "start": (-0.49, -0.11, 0.0)},
    "follower2": {"l": 1.054, "phi": 0.2109, "start": (-1.03, -0.22, 0.0)},
}

#: Table 6 (follower 1), as printed: (low, high) of each error range, m and rad
TABLE6 = {
    "pid": {"distance_error": (-0.02, 0.035), "bearing_error": (-0.15, 0.05)},
    "flatness": {"distance_error": (0.018, 0.0), "bearing_error": (0.1, 0.0)},
}

#: Section 5.2.2.1: follower 2's PID error ranges (follower 1's are Table 6's), as printed: (low, high), m and rad
FOLLOWER2_PID_RANGES = {"distance_error": (-0.035, 0.028), "bearing_error": (-0.06, 0.05)}

#: Section 4.4 (Figure 13): the open-loop end point (x m, y m), as printed
FIG13_END = (0.78, 1.25)

#: Flatness gains (eqs 51-52, 63-64) ``rho0_x, rho1_x, rho0_y, rho1_y``: section 4.4 (leader)
#: and sections 5.2.2.1-5.2.2.2 (followers)
FLATNESS_GAINS = {
    "leader": {"rho0_x": 2.0, "rho1_x": 1.0, "rho0_y": 9.0, "rho1_y": 6.0},
    "follower1": {"rho0_x": 3.0, "rho1_x": 2.0, "rho0_y": 8.0, "rho1_y": 5.0},
    "follower2": {"rho0_x": 2.0, "rho1_x": 1.0, "rho0_y": 9.0, "rho1_y": 6.0},
}

#: PID gains of eq 68 (section 5.2.2)
PID_GAINS = {
    "follower1": {"kp_x": 5.028, "ki_x": 0.197, "kd_x": -0.217, "kp_y": 10.0, "ki_y": 0.2, "kd_y": 1.0},
    "follower2": {"kp_x": 6.064, "ki_x": 0.169, "kd_x": -0.256, "kp_y": 9.84, "ki_y": 0.24, "kd_y": 1.04},
}
