"""The link, measured once at the start of a run, and the motion tolerances
it widens.

:func:`measure_link` (kept as ``session_.link``) measures the round trip of a
getter and the jitter of the sampling period; :class:`MotionTolerances`
widens every timing tolerance of the motion checks by them, by the command
cycle and by ``--timeout-scale``, and every distance by the profile's
feedback noise.
"""

from __future__ import annotations

import statistics
import time
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from conformance.link.client import ArmClient
from conformance.spec.tolerances import (
    CARTESIAN_REACHED_M,
    CARTESIAN_REACHED_RAD,
    DEPARTURE_THRESHOLD_RAD,
    FIT_MIN_SAMPLES,
    FIT_WINDOW_CYCLES,
    FIT_WINDOW_MIN_S,
    LINK_PROBE_CALLS,
    LINK_PROBE_SAMPLES,
    PATH_DEVIATION_M,
    PATH_DEVIATION_RAD,
    POSE_REACHED_RAD,
    Timing,
)
from conformance.spec.vocabulary import BROKEN_LINK
from conformance.suite.checks import CaseError, describe_reply
from conformance.suite.sampling import Sampler


@dataclass(frozen=True)
class LinkStats:
    """Round trips and sampling jitter measured at the start of a run."""

    rtt_median_s: float
    rtt_p95_s: float
    sample_period_s: float  # median period the sampler achieved
    sample_jitter_s: float  # p95 of |period - median period|

    @property
    def time_uncertainty_s(self) -> float:
        """How far a sample's timestamp may be from the instant it shows."""
        return self.rtt_p95_s / 2.0 + self.sample_jitter_s

    def describe(self) -> str:
        return (
            f"round trip median {self.rtt_median_s * 1e3:.3f} ms, p95 "
            f"{self.rtt_p95_s * 1e3:.3f} ms; sampling period "
            f"{self.sample_period_s * 1e3:.3f} ms, jitter "
            f"{self.sample_jitter_s * 1e3:.3f} ms"
        )


# Before a run has measured its link: no widening beyond the command cycle.
NO_LINK = LinkStats(0.0, 0.0, 0.0, 0.0)


def _percentile(values: Sequence[float], q: float) -> float:
    return float(np.percentile(np.asarray(values, dtype=float), q)) if values else 0.0


def measure_link(
    common: ArmClient,
    middle: ArmClient | None,
    timing: Timing,
    calls: int = LINK_PROBE_CALLS,
    samples: int = LINK_PROBE_SAMPLES,
) -> LinkStats:
    """Round trip of ``getState`` and the jitter of a sampler at rest.

    Raises :class:`CaseError` (rule ``"run"``) if the link breaks.
    """
    rtts: list[float] = []
    for _ in range(calls):
        reply = common.call("getState")
        if reply.reply_class in BROKEN_LINK:
            raise CaseError("run", f"getState: {describe_reply(reply)}")
        rtts.append(reply.record.duration_s)
    sampler = Sampler(common, middle, common.recorder, timing)
    sampler.start()
    deadline = time.monotonic() + timing.settle_s
    while len(sampler.trace.joints) < samples and time.monotonic() < deadline:
        time.sleep(timing.poll_interval_s)
    trace = sampler.stop()
    times = [s.t for s in trace.joints]
    periods = [b - a for a, b in zip(times, times[1:], strict=False)]
    median = statistics.median(periods) if periods else 0.0
    jitter = _percentile([abs(p - median) for p in periods], 95)
    return LinkStats(
        rtt_median_s=statistics.median(rtts) if rtts else 0.0,
        rtt_p95_s=_percentile(rtts, 95),
        sample_period_s=median,
        sample_jitter_s=jitter,
    )


@dataclass(frozen=True)
class MotionTolerances:
    """Every tolerance a motion check uses, for one run.

    ``time_s``: how far in time a sample may be from what it shows (one
    command cycle of feedback staleness plus the link's uncertainty), scaled
    by ``--timeout-scale``. Distances: ``noise`` (the profile's feedback
    noise) widens each.
    """

    timing: Timing
    link: LinkStats = NO_LINK
    noise: float = 0.0

    @property
    def time_s(self) -> float:
        return (self.timing.cmd_cycle_s + self.link.time_uncertainty_s) * max(
            1.0, self.timing.scale
        )

    @property
    def reached_rad(self) -> float:
        return POSE_REACHED_RAD + self.noise

    @property
    def reached_m(self) -> float:
        return CARTESIAN_REACHED_M + self.noise

    @property
    def reached_rot_rad(self) -> float:
        return CARTESIAN_REACHED_RAD + self.noise

    @property
    def path_m(self) -> float:
        return PATH_DEVIATION_M + self.noise

    @property
    def path_rad(self) -> float:
        return PATH_DEVIATION_RAD + self.noise

    @property
    def departure(self) -> float:
        return DEPARTURE_THRESHOLD_RAD + 10.0 * self.noise

    @property
    def fit_window_s(self) -> float:
        """The span of one fit window: several cycles and several samples."""
        by_samples = FIT_MIN_SAMPLES * max(
            self.link.sample_period_s, self.timing.poll_interval_s
        )
        return max(
            FIT_WINDOW_CYCLES * self.timing.cmd_cycle_s, by_samples, FIT_WINDOW_MIN_S
        )

    def sample_time_bound_s(self, half_call_s: float) -> float:
        """How far a sample's timestamp (its call's midpoint) may be from the
        instant the arm answered: within the call, ``half_call_s`` either
        way; scaled by ``--timeout-scale`` as every timing tolerance. The
        fits' worst-case rate and curvature errors follow (estimators.Fit)."""
        return half_call_s * max(1.0, self.timing.scale)

    @property
    def staleness_s(self) -> float:
        """How old the feedback may be when the arm answers: one command
        cycle (the estimators' drift of it across a window, estimators.Fit)."""
        return self.timing.cmd_cycle_s * max(1.0, self.timing.scale)

    @property
    def state_lag_s(self) -> float:
        return self.timing.state_lag_s + self.time_s

    @classmethod
    def for_session(cls, session_) -> MotionTolerances:
        return cls(
            timing=session_.timing,
            link=getattr(session_, "link", None) or NO_LINK,
            noise=float(session_.profile.feedback_noise),
        )
