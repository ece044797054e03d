"""The columns of the candidate table ``obs[agent]["candidates"]`` (K, 8) float32.

One row per candidate of the server's merged table (the rows of
``env.unwrapped.decision.candidates.xy_m``, in that order); rows past the last candidate are all
zero. Index a table with these names rather than bare numbers::

    from acslam_env.frontiers.columns import CandidateColumn
    lengths = obs["robot_0"]["candidates"][:, CandidateColumn.PATH_M]
"""

from __future__ import annotations

import enum

__all__ = ["CandidateColumn"]


class CandidateColumn(enum.IntEnum):
    """Column index of one candidate feature (as described in ``acslam_env.env``).

    Attributes:
        VALID: 1 on a row that holds a candidate, 0 on a padding row.
        DX: x of the candidate in the robot's heading frame [m] (ahead positive).
        DY: y of the candidate in the robot's heading frame [m] (left positive).
        PATH_M: path length to the candidate on the robot's own map [m]; -1 when the robot is
            not idle or the candidate is unreachable.
        UNKNOWN: unknown fraction [0, 1] of the merged map within ``info_radius_m`` of the
            candidate.
        ROBOT_M: distance from the candidate to the nearest other robot [m]; -1: none.
        GOAL_M: distance from the candidate to the nearest other robot's goal [m]; -1: none.
        OWN: 1 when the robot's own map has this frontier, 0 when only other robots' maps
            have it.
    """

    VALID = 0
    DX = 1
    DY = 2
    PATH_M = 3
    UNKNOWN = 4
    ROBOT_M = 5
    GOAL_M = 6
    OWN = 7
