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
# ... and at least this many times the longest motion the suite commands, at
# the speeds and acceleration times the arm reports (motion_time_s): an arm
# slowed by its settings (a legal 0.1 x its rated speeds) takes longer.
SETTLE_MOTION_FACTOR = 2.0
# How many command cycles a state bit may lag behind the event it reports.
STATE_LAG_CYCLES = 5
# What the suite adds to that lag where it judges a bit against its own clock
# (s, before --timeout-scale): the host's scheduling and the motion estimators'
# own lag (issue 19 is to derive it from the measurement).
STATE_LAG_HOST_MARGIN_S = 0.05
# Polling faster than this only loads the link; slower misses short events.
MIN_POLL_INTERVAL_S = 0.001
# Distance within which the arm counts as at a pose it was sent to (rad or m).
POSE_REACHED_RAD = 1e-3
# A setting read back after an OK set equals the value set up to this
# relative error (an arm may store it in another unit; the verifier's too).
READBACK_RELATIVE = 1e-9
# Cartesian distance the suite's alarm-provoking arc reaches past its box (m).
ALARM_ARC_RADIUS_M = 0.05
ALARM_BOX_MARGIN_M = 0.002
# Half the joint move the suite uses to look for a path that leaves its box.
ALARM_JOINT_STEP_RAD = 0.2
# Joint steps kept inside the Cartesian soft-limit box by the URDF's FK
# (conformance.suite.cartesian_fit): this far inside it (m), judged at this
# many points along the PTP path, with at most this many halvings of an axis.
BOX_FIT_MARGIN_M = 0.005
BOX_FIT_PATH_SAMPLES = 25
BOX_FIT_ROUNDS = 8

# Spec 3: a rotation counts as orthonormal when RᵀR = I and det R = 1 within
# this (strategies, the envelope, the cases and the verifier all judge by it).
ORTHONORMAL_TOLERANCE = 1e-6
# Cartesian feedback agrees with what a frame change predicts within this (m,
# and rad for rotation entries), plus what the joint noise moves the tool by
# (frame_tolerance_m): each axis over a lever this long (m per rad; at least
# 1, which bounds the rotation entries too). The suite's MID.FRAME.* cases
# and the verifier.
FRAME_TOLERANCE_M = 1e-6
FRAME_NOISE_LEVER_M = 2.0


def frame_tolerance_m(feedback_noise: float, axis_num: int) -> float:
    """How far two poses read at rest may differ with nothing moved (m, and
    rad for rotation entries). Two readings of one axis differ by up to the
    feedback noise (peak to peak); an axis turned by that moves each rotation
    entry by at most as much and the position by at most as much times its
    lever, and the axes' effects add (a seven-axis arm with noise 7e-5 rad
    read 1.5e-4 apart, past a bound of one lever's worth)."""
    return FRAME_TOLERANCE_M + feedback_noise * max(1, axis_num) * FRAME_NOISE_LEVER_M


# -- watching motions (suite/sampling.py, link_timing.py, motion_checks.py) ---
# Getter calls the run makes to measure its round trip, and samples to measure
# the sampler's period jitter, at the start of the run.
LINK_PROBE_CALLS = 200
LINK_PROBE_SAMPLES = 60
# Final Cartesian pose within these of the target (m, rad).
CARTESIAN_REACHED_M = 1e-3
CARTESIAN_REACHED_RAD = 2e-3
# Largest deviation of a sample from the commanded line or arc (m) and of the
# orientation from its monotonic course (rad).
PATH_DEVIATION_M = 1e-3
PATH_DEVIATION_RAD = 5e-3
# Normalised progress (0..1) of axes (PTP) or of orientation and position
# (linear) may disagree by this much, before the time uncertainty.
PROGRESS_TOLERANCE = 0.05
# Axes moving less than this (rad or m) are left out of the progress check.
SYNC_MIN_DISPLACEMENT_RAD = 0.01
# A joint farther than this from where it stood has departed (rad or m).
DEPARTURE_THRESHOLD_RAD = 1e-5
# Samples in a row that must agree before the arm counts as at rest.
REST_CONFIRM_SAMPLES = 3
# Joint readings in a row that must agree, with the moving bit clear, once the
# bit has been seen working in the run (the known-state reset's rest).
REST_SAMPLES_WITH_BIT = 2
# Where the moving bit has not been seen working in the run, the joints must
# keep still over this many command cycles (a window in time, not samples: a
# decelerating arm's last few fast readings can agree to within the noise).
STILL_WINDOW_CYCLES = 10
# Joint readings that spread by less than this many times the feedback noise
# (or DEPARTURE_THRESHOLD_RAD, whichever is more) count as still.
REST_NOISE_FACTOR = 4.0


# Two joint readings around a refused command that differ by no more than
# this (or the profile's feedback noise, peak to peak) show nothing moved.
UNMOVED_RAD = 1e-6


def unmoved_rad(feedback_noise: float) -> float:
    """How far two readings may differ where nothing moved (rad or m)."""
    return max(UNMOVED_RAD, feedback_noise)


def still_rad(feedback_noise: float) -> float:
    """How far joint readings of an arm at rest may spread (rad or m)."""
    return max(DEPARTURE_THRESHOLD_RAD, REST_NOISE_FACTOR * feedback_noise)


# Fit windows span at least this many command cycles, samples and seconds.
FIT_WINDOW_CYCLES = 10
FIT_MIN_SAMPLES = 6
FIT_WINDOW_MIN_S = 0.02
# A fitted rate's uncertainty is this many standard errors of the fit.
FIT_UNCERTAINTY_SIGMAS = 3.0


def motion_time_s(
    distance: float, max_speeds, ratio_percent: float, accel_time_s: float
) -> float:
    """How long a PTP motion of ``distance`` (rad or m on every axis) takes
    on its slowest axis: at ``ratio_percent`` of that axis's maximum speed,
    plus an acceleration and a deceleration of ``accel_time_s`` each."""
    slowest = min(float(v) for v in max_speeds) * ratio_percent / 100.0
    return distance / slowest + 2.0 * accel_time_s


@dataclass(frozen=True)
class Timing:
    """Time limits of one run, from the arm's cycle and the scale factor.

    ``motion_s``: the longest motion the suite commands on this arm, from
    what it reports (:func:`motion_time_s`; 0 when unknown), which the settle
    time covers SETTLE_MOTION_FACTOR times over.
    """

    cmd_cycle_s: float
    scale: float = 1.0
    motion_s: float = 0.0

    @property
    def poll_interval_s(self) -> float:
        return max(self.cmd_cycle_s, MIN_POLL_INTERVAL_S)

    @property
    def arm_lag_s(self) -> float:
        """How long the arm may take, on its own clock, to show an event in its
        state bits: STATE_LAG_CYCLES cycles. A reading sent at least this long
        after the reply to a command shows the command's effect (the link only
        delays the reading further), so the suite waits this long, not
        ``state_lag_s``, before a reading it judges by a model of states
        rather than by time (the stateful case)."""
        return STATE_LAG_CYCLES * self.cmd_cycle_s * self.scale

    @property
    def state_lag_s(self) -> float:
        """How long after an event its state bit must show it, as the suite
        measures it on its own clock (the arm's lag, and a margin for the host:
        scheduling and the estimators' own lag)."""
        return self.arm_lag_s + STATE_LAG_HOST_MARGIN_S * self.scale

    @property
    def settle_s(self) -> float:
        """The longest the suite waits for a small motion to come to rest."""
        return max(SETTLE_MOTION_LIMIT_S, SETTLE_MOTION_FACTOR * self.motion_s) * (
            self.scale
        )

    @property
    def still_window_s(self) -> float:
        """How long the joints must keep still to count as at rest where the
        moving bit cannot be relied on (STILL_WINDOW_CYCLES)."""
        return STILL_WINDOW_CYCLES * self.cmd_cycle_s * self.scale


# -- data ports (spec section 4, conformance/cases/test_s4_ports.py) ----------
# PORT.FB.1: the median period of the feedback stamps within this share of
# cmdCycle (the spec's 10 %).
PORT_PERIOD_TOLERANCE = 0.10
# Feedback samples a case collects to judge the stream (PORT.FB.1).
PORT_OBSERVE_SAMPLES = 50
# PORT.CMD.1: cycles within which the feedback must reach a command, besides
# the link's round trip and the reader's poll.
PORT_FOLLOW_CYCLES = 5
# The speed of the suite's command ramps: this share of the slowest axis's
# maximum speed when the arm's URDF gives it, else PORT_RAMP_SPEED_RAD_S.
PORT_RAMP_SHARE_OF_MAX = 0.25
PORT_RAMP_SPEED_RAD_S = 0.2
# How far the suite's command ramps go from the start pose (rad or m).
PORT_RAMP_STEP_RAD = 0.05
# PORT.CMD.3: the step sent needs this many times an axis's maximum speed to
# be reached in one cycle; its speed is judged over windows of this many
# cycles of the component's own stamps, within this share of the maximum.
PORT_OVERSPEED_FACTOR = 4.0
PORT_SPEED_WINDOW_CYCLES = 3
PORT_SPEED_TOLERANCE = 0.05
# PORT.CMD.2: the soft limit the suite sets lies this far beyond the start
# pose, and its ramp aims twice as far (rad or m).
PORT_LIMIT_MARGIN_RAD = 0.02
# PORT.CMD.4: feedback that must stand still moves less than this (rad or m).
PORT_STILL_RAD = 1e-4
# Hold the last command this many cycles after a ramp, for the arm to settle.
PORT_HOLD_CYCLES = 20
# The suite's sender: a send later than this share of a cycle is late, and a
# stream with more late sends than PORT_SENDER_LATE_SHARE is the suite's own
# failure (the case is an error, never the arm's fail).
PORT_SENDER_LATE_CYCLES = 0.5
PORT_SENDER_LATE_SHARE = 0.05


# A sampled call that took more than this many times the trace's median call
# time (and more than the floor, in s) is left out of rate fits: its midpoint
# timestamp is too uncertain (a stalled client or link, not the arm).
TIMELY_FACTOR = 3.0
TIMELY_FLOOR_S = 0.0005
