"""Localization back-ends behind one interface: each keeps a robot's estimated pose in its own
frame (its start pose), from what the robot can know (odometry) and, for ``perfect``, the truth.
"""

from __future__ import annotations

import numpy as np

from acslam_env.geometry import compose, relative


class PerfectLocalization:
    """The estimate is the true pose, in the robot's frame (an oracle, for ablations)."""

    name = "perfect"

    def __init__(self, start_pose_world: np.ndarray) -> None:
        self._start = np.asarray(start_pose_world, dtype=np.float64)
        self.pose = np.zeros(3)

    def update(self, odometry: np.ndarray, true_pose_world: np.ndarray) -> np.ndarray:
        self.pose = relative(self._start, true_pose_world)
        return self.pose


class OdometryLocalization:
    """Dead reckoning: the estimate integrates noisy odometry and drifts without bound."""

    name = "odometry"

    def __init__(self, start_pose_world: np.ndarray) -> None:
        self.pose = np.zeros(3)

    def update(self, odometry: np.ndarray, true_pose_world: np.ndarray) -> np.ndarray:
        self.pose = compose(self.pose, odometry)
        return self.pose


LOCALIZATION = {cls.name: cls for cls in (PerfectLocalization, OdometryLocalization)}
