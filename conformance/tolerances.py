"""Every tolerance and time limit the suite judges by: one home for each.

Times derive from the arm's own command cycle (``ManipInfo.cmdCycle``) and the
one global scale factor ``--timeout-scale``; distances from the profile's
feedback noise. No case writes a bare number of its own.
"""

from __future__ import annotations

from dataclasses import dataclass

# A motion the suite commands while bringing the arm to a known state is small;
# it may take this long at the lowest speed the suite uses, before scaling.
SETTLE_MOTION_LIMIT_S = 10.0
# How many command cycles a state bit may lag behind the event it reports.
STATE_LAG_CYCLES = 5
# Polling faster than this only loads the link; slower misses short events.
MIN_POLL_INTERVAL_S = 0.001
# Distance within which the arm counts as at a pose it was sent to (rad or m).
POSE_REACHED_RAD = 1e-3
# Cartesian distance the suite's alarm-provoking arc reaches past its box (m).
ALARM_ARC_RADIUS_M = 0.05
ALARM_BOX_MARGIN_M = 0.002


@dataclass(frozen=True)
class Timing:
    """Time limits of one run, from the arm's cycle and the scale factor."""

    cmd_cycle_s: float
    scale: float = 1.0

    @property
    def poll_interval_s(self) -> float:
        return max(self.cmd_cycle_s, MIN_POLL_INTERVAL_S)

    @property
    def state_lag_s(self) -> float:
        """How long after an event its state bit must show it."""
        return STATE_LAG_CYCLES * self.cmd_cycle_s * self.scale + 0.05 * self.scale

    @property
    def settle_s(self) -> float:
        """The longest the suite waits for a small motion to come to rest."""
        return SETTLE_MOTION_LIMIT_S * self.scale
