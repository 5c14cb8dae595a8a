"""The testable sentences of chapters 3-6, quoted (one line each, with the line of the text).

Judged by :mod:`derive.errata.claims` (what SymPy decides) and by the review stage
(``review/``, what a simulation decides).
"""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class Claim:
    """A sentence of chapters 3-6 that numbers can test."""

    key: str
    where: str
    quote: str
    line: int


CLAIMS: tuple[Claim, ...] = (
    Claim("spin", "section 3.2", "the robot will rotate about its vertical axis when the two wheels [are] propelled at "
          "equal speed and in the same direction; ... a linear trajectory when ... equal speed but in opposing "
          "direction", 293),
    Claim("singular", "section 4.2.1", "F_ddot is linear with respect to the new input u_bar and omega if and only "
                                       "if v is not equal to zero", 544),
    Claim("stable", "section 4.4", "if the control laws gains are correctly chosen, that can ensure exponential "
                                   "stability "
          "(rho_0x = 2, rho_1x = 1, rho~_1y = 6, rho~_0y = 9)", 680),
    Claim("open_loop_fig13", "section 4.4", "in Figure 13 [open loop] ... the actual value was found to be 0.78m "
                                            "... the final "
          "y-coordinate value reached by the WMR was 1.25m", 696),
    Claim("pid_ranges", "section 5.2.2.1", "[PID, follower 1] distance error ranging from -0.02m to 0.035m ... "
                                           "bearing -0.15 rad "
          "to 0.05rad; [follower 2] -0.035m to 0.028m ... -0.06rad to 0.05rad", 868),
    Claim("converges", "section 5.2.2.2", "it can be seen that the error converges to zero and thus a constant "
                                          "distance and bearing is maintained", 920),
    Claim("table6", "section 5.2.3", "Table 6: PID -0.02 to 0.035 m, -0.15 to 0.05 rad; flatness-based 0.018 to 0 "
                                     "m, 0.1 to 0 rad", 973),
    Claim("pid_saturates", "section 5.2.3", "when trying to tune the PID further so as to get more accurate "
                                            "control, it became "
          "saturated, but the gains of the flat controller were increased easily without any saturation", 979),
    Claim("cost", "section 6.2", "all the robot states and inputs can be determined from these outputs without "
                                 "integration. "
          "This reduces the computational cost", 999),
)
