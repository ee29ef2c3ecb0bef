"""The arm's axes where getManipInfo cannot say: taken from what else the arm
shows (:func:`guess_axes`), for the run's note and the cases that need the
count."""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class AxesGuess:
    """What the suite takes the arm's axes to be when getManipInfo cannot say:
    ``axis_num`` arm axes, and a gripper axis after them in the feedback."""

    axis_num: int
    is_gripper: bool
    source: str  # for the run's note: where the count was taken from


def guess_axes(
    feedback_len: int, soft_limit_len: int, profile_axes: int | None
) -> AxesGuess | str:
    """The arm's axes from what else it shows, or why they cannot be known.

    The profile's joint box (one range per arm axis) decides when it is given;
    else getFeedbackPosJoint's length does, getSoftLimitJoint's (one range per
    arm axis, the gripper excluded) telling a gripper axis apart: the same
    length is no gripper, one less is a gripper. Any other combination leaves
    the count unknown.
    """
    if profile_axes is not None:
        if feedback_len in (profile_axes, profile_axes + 1):
            return AxesGuess(
                profile_axes,
                feedback_len == profile_axes + 1,
                "the profile's joint box and getFeedbackPosJoint's length",
            )
        return (
            f"the profile's joint box has {profile_axes} axes but "
            f"getFeedbackPosJoint gives {feedback_len} values"
        )
    if soft_limit_len >= 1 and feedback_len in (soft_limit_len, soft_limit_len + 1):
        return AxesGuess(
            soft_limit_len,
            feedback_len == soft_limit_len + 1,
            "getFeedbackPosJoint's length (and getSoftLimitJoint's)",
        )
    return (
        f"getFeedbackPosJoint gives {feedback_len} values and getSoftLimitJoint "
        f"{soft_limit_len} ranges: the axis count is not known"
    )
