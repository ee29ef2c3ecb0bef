"""Hypothesis strategies for the JARA_ARM IDL types: valid values, and each kind
of invalid one.

Cases draw operation arguments from here: a *valid* draw must be answered OK,
an *invalid* draw ``VALUE_ERR``. Being wrong about validity would accuse a good
arm, so valid values are drawn only inside bounds the caller passes (what the
arm reported, or the profile's envelope), and every invalid value breaks
exactly one condition the spec names, by a clear margin, with everything else
about it valid.

Values are plain Python, ready for omniORBpy:

- ``JointPos`` / ``DoubleSeq``: ``list[float]``;
- ``LimitValue``: ``(lower, upper)``; ``LimitSeq``: a list of those. The caller
  builds ``JARA_ARM.LimitValue(upper=..., lower=...)`` (IDL order upper, lower);
- ``HgMatrix``: ``[[r00, r01, r02, px], [r10, r11, r12, py], [r20, r21, r22, pz]]``;
- ``CartesianSpeed``: ``(translation, rotation)``;
- ratios (``ULONG``): ``int``.

A ``Box`` is a sequence of per-axis ``(lower, upper)`` ranges, finite, with
lower <= upper; a malformed bound raises ``ValueError`` naming it when the
strategy is built.

Valid values
    ``valid_joint_pos(box, margin=0.0)``: one value per axis inside the box
        (shrunk by ``margin`` on each side). Endpoints included: the spec
        refuses only targets *outside* the soft limits.
    ``valid_limit_seq(bounds, min_width=LIMIT_MIN_WIDTH_RAD_OR_M, containing=None)``
        and ``valid_limit_value(bound, ...)``: sub-ranges of the bounds with
        upper - lower >= min_width (up to rounding). Never an empty
        (lower == upper) range, which an arm may reasonably refuse. With
        ``containing``, each range holds that point (e.g. the current position,
        so that setting the limits cannot leave the arm outside them).
    ``valid_rotation(max_angle_rad=pi)``: 3x3 rotation from a uniformly random
        unit quaternion (Shoemake), rotation angle scaled into
        [0, max_angle_rad]; RᵀR = I to 1e-12, det +1.
    ``valid_hg_matrix(position_box, max_angle_rad=pi)``: such a rotation plus a
        translation inside the box.
    ``valid_positive_seq(upper, min_fraction=MIN_SPEED_FRACTION)``: one value per
        axis in [min_fraction * upper_i, upper_i] (setMaxSpeedJoint).
    ``valid_cartesian_speed(upper, min_fraction=...)``: ``(translation, rotation)``
        likewise (setMaxSpeedCartesian).
    ``valid_speed_ratio()``: 1..100 (setSpeedJoint/Cartesian).
    ``zero_speed_ratio()``: 0 alone: a Ruling with a lenient alternative
        (MID.SPEED.1), so the case must judge it apart.
    ``valid_gripper_ratio()``: 0..100 (moveGripper; 0 is fully closed).
    ``valid_time_s(lower, upper)``: a time in [lower, upper] s, lower > 0.

Invalid values: each ``invalid_*`` strategy draws ``Invalid(kind, value,
detail)``; ``invalid.reason`` reads e.g. "lower > upper on axis 3 (0.5 > 0.2)",
so a case can say "VALUE_ERR expected for a LimitSeq with " + reason. Each
takes ``kinds=`` (InvalidKind members or their string values) to draw only
some kinds, so one case per kind names what was wrong; the kinds each offers
are in the matching ``*_INVALID_KINDS`` tuple.
    ``invalid_joint_pos(box)``: WRONG_LENGTH, NAN, INF.
    ``joint_pos_outside(box, min_gap=CLEAR_GAP_RAD_OR_M)``: OUTSIDE_LIMITS
        (kept apart: setHome must refuse it, a move may instead stop at the
        limit with an alarm, COMMON.LIMIT.4).
    ``invalid_limit_seq(bounds)``: WRONG_LENGTH, NAN, LOWER_ABOVE_UPPER.
    ``invalid_limit_value(bound)``: NAN, LOWER_ABOVE_UPPER.
    ``invalid_rotation()`` / ``invalid_hg_matrix(position_box)``: SCALED,
        SHEARED, REFLECTION, SINGULAR, NAN, INF, each missing the spec's 1e-6
        orthonormality test by at least ``NON_ORTHONORMAL_MIN_ERROR``.
    ``invalid_positive_seq(upper)``: WRONG_LENGTH, NOT_POSITIVE, NAN.
    ``invalid_cartesian_speed(upper)``: NOT_POSITIVE, NAN.
    ``invalid_ratio()``: ABOVE_100 (101 .. 2**32-1).
    ``invalid_time_s()``: NOT_POSITIVE, NAN.
    ``time_below_minimum_s(minimum_s)``: BELOW_MINIMUM (MID.ACCEL.2).
Generic building blocks: ``wrong_length(per_axis)``, ``with_nan(values)``,
``with_inf(values)``.

What is deliberately *not* called invalid, because the spec does not make an
arm refuse it: +inf as a maximum speed or as a limit bound, NaN/inf in an
HgMatrix's translation (the spec names only a non-orthonormal rotation), an
all-zero rotation (the original says "the offset is 0", which an arm may read
as "no offset").

Everything shrinks toward simple values: short lengths (0 first), axis 0,
identity rotations, the simplest numbers the bounds allow.
"""

from __future__ import annotations

import functools
import math
from collections.abc import Callable, Collection, Hashable, Mapping, Sequence
from dataclasses import dataclass
from enum import Enum
from typing import Any, Generic, TypeVar

from hypothesis import strategies as st
from hypothesis.strategies import SearchStrategy

T = TypeVar("T")
Range = tuple[float, float]
Box = Sequence[Range]
PositionBox = tuple[Range, Range, Range]
Matrix = list[list[float]]

# Invalid rotations miss that test by at least this much (max |RᵀR - I| or
# |det R - 1|), a thousand times the tolerance, so no arm's rounding blurs it.
NON_ORTHONORMAL_MIN_ERROR = 1e-3
# Narrowest valid limit range drawn (rad or m, the axis's unit): an empty or
# near-empty range is something an arm may reasonably refuse.
LIMIT_MIN_WIDTH_RAD_OR_M = 1e-3
# How far an invalid value lies beyond the bound it breaks (rad or m), well
# beyond the feedback tolerance a case judges with.
CLEAR_GAP_RAD_OR_M = 1e-2
# Valid speeds are drawn down to this fraction of the arm's maximum: smaller
# ones are valid but would make any motion that follows take forever.
MIN_SPEED_FRACTION = 0.01
# A time "below the minimum" is at most this fraction of the minimum.
BELOW_MINIMUM_FRACTION = 0.99
# The "huge" wrong length: far beyond any arm's axes, yet a LimitSeq of it
# (16 bytes an entry) stays well under every ORB's default message size
# (omniORB: 2 MiB), so a refusal cannot be a MARSHAL error.
HUGE_SEQ_LENGTH = 4096
# How many extra lengths beyond the axis count a wrong length explores.
WRONG_LENGTH_EXTRA = 3
MAX_RATIO_PERCENT = 100
ULONG_MAX = 2**32 - 1


class InvalidKind(str, Enum):
    """What is wrong with an invalid value; ``phrase`` is for messages."""

    WRONG_LENGTH = "wrong_length"
    NAN = "nan"
    INF = "inf"
    LOWER_ABOVE_UPPER = "lower_above_upper"
    OUTSIDE_LIMITS = "outside_limits"
    NOT_POSITIVE = "not_positive"
    ABOVE_100 = "above_100"
    BELOW_MINIMUM = "below_minimum"
    SCALED = "scaled"
    SHEARED = "sheared"
    REFLECTION = "reflection"
    SINGULAR = "singular"

    @property
    def phrase(self) -> str:
        return _PHRASES[self]


_PHRASES: dict[InvalidKind, str] = {
    InvalidKind.WRONG_LENGTH: "wrong length",
    InvalidKind.NAN: "NaN",
    InvalidKind.INF: "an infinite value",
    InvalidKind.LOWER_ABOVE_UPPER: "lower > upper",
    InvalidKind.OUTSIDE_LIMITS: "a value outside the limits",
    InvalidKind.NOT_POSITIVE: "a value <= 0",
    InvalidKind.ABOVE_100: "a ratio above 100",
    InvalidKind.BELOW_MINIMUM: "a value below the minimum",
    InvalidKind.SCALED: "a scaled rotation (not orthonormal)",
    InvalidKind.SHEARED: "a sheared rotation (not orthonormal, det 1)",
    InvalidKind.REFLECTION: "a reflection (det -1)",
    InvalidKind.SINGULAR: "a singular rotation (det 0)",
}


@dataclass(frozen=True)
class Invalid(Generic[T]):
    """An invalid argument: what is wrong (``kind``), the value, and where."""

    kind: InvalidKind
    value: T
    detail: str

    @property
    def reason(self) -> str:
        """E.g. "lower > upper on axis 3 (0.5 > 0.2)"."""
        return f"{self.kind.phrase} {self.detail}"


JOINT_POS_INVALID_KINDS = (InvalidKind.WRONG_LENGTH, InvalidKind.NAN, InvalidKind.INF)
LIMIT_SEQ_INVALID_KINDS = (
    InvalidKind.WRONG_LENGTH,
    InvalidKind.NAN,
    InvalidKind.LOWER_ABOVE_UPPER,
)
LIMIT_VALUE_INVALID_KINDS = (InvalidKind.NAN, InvalidKind.LOWER_ABOVE_UPPER)
ROTATION_INVALID_KINDS = (
    InvalidKind.SCALED,
    InvalidKind.SHEARED,
    InvalidKind.REFLECTION,
    InvalidKind.SINGULAR,
    InvalidKind.NAN,
    InvalidKind.INF,
)
POSITIVE_SEQ_INVALID_KINDS = (
    InvalidKind.WRONG_LENGTH,
    InvalidKind.NOT_POSITIVE,
    InvalidKind.NAN,
)
POSITIVE_INVALID_KINDS = (InvalidKind.NOT_POSITIVE, InvalidKind.NAN)


# -- argument checks ----------------------------------------------------------


# How many strategies of one constructor are kept for reuse (a run asks for
# a few per arm: its limits, its speeds).
MEMOIZED_STRATEGIES_MAX = 256


def _frozen(value: Any) -> Hashable:
    """A key equal only for arguments equal in value and type (1, 1.0 and
    True apart; lists and tuples alike)."""
    if isinstance(value, (list, tuple)):
        return ("seq", tuple(_frozen(v) for v in value))
    if isinstance(value, (set, frozenset)):
        return ("set", frozenset(_frozen(v) for v in value))
    hash(value)  # TypeError for what cannot be a key
    return (type(value), value)


def _memoized(build: Callable[..., SearchStrategy]) -> Callable[..., SearchStrategy]:
    """``build``'s strategy, built once for equal arguments. A case draws from
    a strategy built for its arm's values, once per Hypothesis example;
    building one costs milliseconds, drawing from a built one far less, and
    Hypothesis draws the same values from both (issue 18)."""
    cache: dict[Hashable, SearchStrategy] = {}

    @functools.wraps(build)
    def cached(*args: Any, **kwargs: Any) -> SearchStrategy:
        try:
            key = _frozen((args, sorted(kwargs.items())))
        except TypeError:
            return build(*args, **kwargs)
        strategy = cache.get(key)
        if strategy is None:
            if len(cache) >= MEMOIZED_STRATEGIES_MAX:
                cache.clear()
            strategy = cache[key] = build(*args, **kwargs)
        return strategy

    return cached


def _check_range(rng: Range, what: str) -> tuple[float, float]:
    try:
        lower, upper = (float(v) for v in rng)
    except (TypeError, ValueError):
        raise ValueError(f"{what} must be a (lower, upper) pair, got {rng!r}") from None
    if not (math.isfinite(lower) and math.isfinite(upper)):
        raise ValueError(f"{what} must be finite, got ({lower}, {upper})")
    if lower > upper:
        raise ValueError(f"{what} has lower > upper: ({lower}, {upper})")
    return lower, upper


def _check_box(box: Box, what: str = "box") -> list[tuple[float, float]]:
    ranges = [_check_range(r, f"{what} axis {i}") for i, r in enumerate(box)]
    if not ranges:
        raise ValueError(f"{what} has no axis (an arm has at least one)")
    return ranges


def _check_positive(value: float, what: str) -> float:
    value = float(value)
    if not (math.isfinite(value) and value > 0):
        raise ValueError(f"{what} must be finite and > 0, got {value}")
    return value


def _check_fraction(value: float, what: str) -> float:
    value = float(value)
    if not 0 < value <= 1:
        raise ValueError(f"{what} must be in (0, 1], got {value}")
    return value


def _pick(
    table: Mapping[InvalidKind, SearchStrategy[Invalid[T]]],
    kinds: Collection[InvalidKind] | None,
    what: str,
) -> SearchStrategy[Invalid[T]]:
    """One strategy over the chosen kinds (``None``: all), in the table's order."""
    if kinds is None:
        chosen = list(table)
    else:
        if isinstance(kinds, str):
            kinds = [kinds]
        unknown = [k for k in kinds if _as_kind(k) not in table]
        if unknown:
            offered = ", ".join(k.value for k in table)
            raise ValueError(
                f"{what} has no invalid kind {', '.join(str(k) for k in unknown)}; "
                f"it offers {offered}"
            )
        wanted = {_as_kind(k) for k in kinds}
        chosen = [k for k in table if k in wanted]
        if not chosen:
            raise ValueError(f"no invalid kind chosen for {what}")
    return st.one_of([table[k] for k in chosen])


def _as_kind(kind: InvalidKind | str) -> InvalidKind | None:
    try:
        return InvalidKind(kind)
    except ValueError:
        return None


def _finite(lower: float, upper: float) -> SearchStrategy[float]:
    return st.floats(lower, upper, allow_nan=False, allow_infinity=False)


# -- generic invalid building blocks -------------------------------------------


def wrong_length(
    per_axis: Sequence[SearchStrategy[T]],
) -> SearchStrategy[Invalid[list[T]]]:
    """Lists of valid elements whose length is not ``len(per_axis)``.

    Lengths 0 .. n-1 and n+1 .. n+WRONG_LENGTH_EXTRA, and now and then
    HUGE_SEQ_LENGTH. Element i is drawn from ``per_axis[i % n]``; the huge
    list repeats one valid set of n elements (drawing thousands would exceed
    Hypothesis's budget and teach nothing more).
    """
    n = len(per_axis)
    if n < 1:
        raise ValueError("wrong_length needs at least one axis")
    lengths = list(range(n)) + list(range(n + 1, n + 1 + WRONG_LENGTH_EXTRA))

    @st.composite
    def draw_wrong(draw: st.DrawFn) -> Invalid[list[T]]:
        # One draw in eight is huge; 0 (not huge) is what shrinking prefers.
        if draw(st.integers(0, 7)) == 7:
            one_set = [draw(s) for s in per_axis]
            value = (one_set * (HUGE_SEQ_LENGTH // n + 1))[:HUGE_SEQ_LENGTH]
        else:
            length = draw(st.sampled_from(lengths))
            value = [draw(per_axis[i % n]) for i in range(length)]
        return Invalid(
            InvalidKind.WRONG_LENGTH, value, f"(length {len(value)} for {n} axes)"
        )

    return draw_wrong()


def _replace_axis(
    values: SearchStrategy[list[float]],
    kind: InvalidKind,
    replacement: SearchStrategy[float],
) -> SearchStrategy[Invalid[list[float]]]:
    @st.composite
    def draw_replaced(draw: st.DrawFn) -> Invalid[list[float]]:
        value = list(draw(values))
        if not value:
            raise ValueError(f"cannot place {kind.phrase} in an empty list")
        axis = draw(st.integers(0, len(value) - 1))
        bad = draw(replacement)
        value[axis] = bad
        return Invalid(kind, value, f"on axis {axis} ({bad})")

    return draw_replaced()


def with_nan(
    values: SearchStrategy[list[float]],
) -> SearchStrategy[Invalid[list[float]]]:
    """A valid list with NaN at a drawn axis."""
    return _replace_axis(values, InvalidKind.NAN, st.just(math.nan))


def with_inf(
    values: SearchStrategy[list[float]],
) -> SearchStrategy[Invalid[list[float]]]:
    """A valid list with +inf or -inf at a drawn axis."""
    return _replace_axis(
        values, InvalidKind.INF, st.sampled_from([math.inf, -math.inf])
    )


# -- JointPos ------------------------------------------------------------------


def _joint_axes(box: Box, margin: float = 0.0) -> list[SearchStrategy[float]]:
    ranges = _check_box(box)
    margin = float(margin)
    if not (math.isfinite(margin) and margin >= 0):
        raise ValueError(f"margin must be finite and >= 0, got {margin}")
    axes = []
    for i, (lower, upper) in enumerate(ranges):
        if upper - lower < 2 * margin:
            raise ValueError(
                f"box axis {i} ({lower}, {upper}) is narrower than twice the "
                f"margin {margin}"
            )
        axes.append(_finite(lower + margin, upper - margin))
    return axes


@_memoized
def valid_joint_pos(box: Box, margin: float = 0.0) -> SearchStrategy[list[float]]:
    """One value per axis inside ``box``, at least ``margin`` from its edges."""
    return st.tuples(*_joint_axes(box, margin)).map(list)


@_memoized
def invalid_joint_pos(
    box: Box, kinds: Collection[InvalidKind] | None = None
) -> SearchStrategy[Invalid[list[float]]]:
    """JointPos the spec makes every operation refuse (MID.PTP.J.1, MID.HOME.2).

    The other values are valid (inside ``box``).
    """
    valid = valid_joint_pos(box)
    table = {
        InvalidKind.WRONG_LENGTH: wrong_length(_joint_axes(box)),
        InvalidKind.NAN: with_nan(valid),
        InvalidKind.INF: with_inf(valid),
    }
    return _pick(table, kinds, "JointPos")


@_memoized
def joint_pos_outside(
    box: Box, min_gap: float = CLEAR_GAP_RAD_OR_M
) -> SearchStrategy[Invalid[list[float]]]:
    """A JointPos inside ``box`` except one axis, beyond one of its bounds.

    That axis lies min_gap to min_gap + (its box width) beyond the bound.
    """
    ranges = _check_box(box)
    min_gap = _check_positive(min_gap, "min_gap")
    inside = valid_joint_pos(box)

    @st.composite
    def draw_outside(draw: st.DrawFn) -> Invalid[list[float]]:
        value = list(draw(inside))
        axis = draw(st.integers(0, len(ranges) - 1))
        lower, upper = ranges[axis]
        beyond = draw(_finite(min_gap, min_gap + (upper - lower)))
        above = draw(st.booleans())
        value[axis] = upper + beyond if above else lower - beyond
        side = f"> upper {upper}" if above else f"< lower {lower}"
        return Invalid(
            InvalidKind.OUTSIDE_LIMITS,
            value,
            f"on axis {axis} ({value[axis]} {side})",
        )

    return draw_outside()


# -- LimitValue / LimitSeq -----------------------------------------------------


def _range_within(
    bound: Range, min_width: float, containing: float | None, what: str
) -> SearchStrategy[tuple[float, float]]:
    """(lower, upper) inside ``bound`` with upper - lower >= min_width."""
    lo, hi = _check_range(bound, what)
    if hi - lo < min_width:
        raise ValueError(f"{what} ({lo}, {hi}) is narrower than min_width {min_width}")
    if containing is not None:
        c = float(containing)
        if not lo <= c <= hi:
            raise ValueError(f"{what} ({lo}, {hi}) does not contain {c}")
    else:
        c = None
    lower_max = hi - min_width if c is None else min(c, hi - min_width)

    @st.composite
    def draw_range(draw: st.DrawFn) -> tuple[float, float]:
        lower = draw(_finite(lo, max(lo, lower_max)))
        upper_min = min(hi, lower + min_width)
        if c is not None:
            upper_min = max(upper_min, c)
        upper = draw(_finite(upper_min, hi))
        return (lower, upper)

    return draw_range()


def _check_min_width(min_width: float) -> float:
    return _check_positive(min_width, "min_width")


@_memoized
def valid_limit_value(
    bound: Range,
    min_width: float = LIMIT_MIN_WIDTH_RAD_OR_M,
    containing: float | None = None,
) -> SearchStrategy[tuple[float, float]]:
    """A ``(lower, upper)`` sub-range of ``bound``, at least ``min_width`` wide."""
    return _range_within(bound, _check_min_width(min_width), containing, "bound")


@_memoized
def valid_limit_seq(
    bounds: Box,
    min_width: float = LIMIT_MIN_WIDTH_RAD_OR_M,
    containing: Sequence[float] | None = None,
) -> SearchStrategy[list[tuple[float, float]]]:
    """One ``(lower, upper)`` sub-range of each bound, at least ``min_width`` wide.

    With ``containing`` (one value per axis), range i contains ``containing[i]``.
    """
    return st.tuples(*_limit_axes(bounds, min_width, containing)).map(list)


def _limit_axes(
    bounds: Box, min_width: float, containing: Sequence[float] | None
) -> list[SearchStrategy[tuple[float, float]]]:
    min_width = _check_min_width(min_width)
    if not list(bounds):
        raise ValueError("bounds has no axis (an arm has at least one)")
    if containing is not None and len(containing) != len(bounds):
        raise ValueError(
            f"containing has {len(containing)} values for {len(bounds)} axes"
        )
    return [
        _range_within(
            b,
            min_width,
            None if containing is None else containing[i],
            f"bounds axis {i}",
        )
        for i, b in enumerate(bounds)
    ]


def _swapped(
    bound: Range, min_width: float, what: str
) -> SearchStrategy[tuple[float, float]]:
    """(lower, upper) inside ``bound`` with lower - upper >= min_width."""
    return _range_within(bound, min_width, None, what).map(lambda r: (r[1], r[0]))


_NAN_PLACES = ("lower", "upper", "lower and upper")


def _nan_range(r: tuple[float, float], place: str) -> tuple[float, float]:
    lower, upper = r
    if "lower" in place:
        lower = math.nan
    if "upper" in place:
        upper = math.nan
    return (lower, upper)


@_memoized
def invalid_limit_value(
    bound: Range,
    kinds: Collection[InvalidKind] | None = None,
    min_width: float = LIMIT_MIN_WIDTH_RAD_OR_M,
) -> SearchStrategy[Invalid[tuple[float, float]]]:
    """LimitValue the spec refuses (MID.LIMIT.1): NaN, or lower > upper.

    A swapped range has lower - upper >= min_width, both inside ``bound``.
    """
    valid = valid_limit_value(bound, min_width)
    nan = st.tuples(valid, st.sampled_from(_NAN_PLACES)).map(
        lambda rp: Invalid(InvalidKind.NAN, _nan_range(*rp), f"(in {rp[1]})")
    )
    swapped = _swapped(bound, min_width, "bound").map(
        lambda r: Invalid(InvalidKind.LOWER_ABOVE_UPPER, r, f"({r[0]} > {r[1]})")
    )
    table = {InvalidKind.NAN: nan, InvalidKind.LOWER_ABOVE_UPPER: swapped}
    return _pick(table, kinds, "LimitValue")


@_memoized
def invalid_limit_seq(
    bounds: Box,
    kinds: Collection[InvalidKind] | None = None,
    min_width: float = LIMIT_MIN_WIDTH_RAD_OR_M,
) -> SearchStrategy[Invalid[list[tuple[float, float]]]]:
    """LimitSeq the spec refuses (COMMON.LIMIT.3): wrong length, NaN, lower > upper.

    One axis is bad (NaN in its lower, upper or both; or swapped with
    lower - upper >= min_width); the others are valid sub-ranges of ``bounds``.
    """
    axes = _limit_axes(bounds, min_width, None)
    valid = st.tuples(*axes).map(list)
    n = len(axes)
    swapped = [_swapped(b, min_width, f"bounds axis {i}") for i, b in enumerate(bounds)]

    @st.composite
    def draw_bad_axis(
        draw: st.DrawFn, kind: InvalidKind
    ) -> Invalid[list[tuple[float, float]]]:
        value = draw(valid)
        axis = draw(st.integers(0, n - 1))
        if kind is InvalidKind.NAN:
            place = draw(st.sampled_from(_NAN_PLACES))
            value[axis] = _nan_range(value[axis], place)
            return Invalid(kind, value, f"on axis {axis} (in {place})")
        value[axis] = draw(swapped[axis])
        return Invalid(
            kind, value, f"on axis {axis} ({value[axis][0]} > {value[axis][1]})"
        )

    table = {
        InvalidKind.WRONG_LENGTH: wrong_length(axes),
        InvalidKind.NAN: draw_bad_axis(InvalidKind.NAN),
        InvalidKind.LOWER_ABOVE_UPPER: draw_bad_axis(InvalidKind.LOWER_ABOVE_UPPER),
    }
    return _pick(table, kinds, "LimitSeq")


# -- rotations and HgMatrix ----------------------------------------------------


def _quaternion_matrix(w: float, x: float, y: float, z: float) -> Matrix:
    norm = math.sqrt(w * w + x * x + y * y + z * z)
    w, x, y, z = w / norm, x / norm, y / norm, z / norm
    return [
        [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
        [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
        [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
    ]


@_memoized
def valid_rotation(max_angle_rad: float = math.pi) -> SearchStrategy[Matrix]:
    """A 3x3 rotation of angle at most ``max_angle_rad``.

    From a unit quaternion uniform on S³ (Shoemake's method: with
    max_angle_rad = pi the rotation is uniform on SO(3)); for a smaller
    maximum its angle is scaled down, keeping the axis. (0, 0, 0) maps to the
    identity, which is what shrinking finds.
    """
    max_angle_rad = float(max_angle_rad)
    if not 0 <= max_angle_rad <= math.pi:
        raise ValueError(f"max_angle_rad must be in [0, pi], got {max_angle_rad}")
    unit = _finite(0.0, 1.0)

    def build(u: tuple[float, float, float]) -> Matrix:
        u1, u2, u3 = u
        w = math.sqrt(1 - u1) * math.cos(2 * math.pi * u2)
        x = math.sqrt(1 - u1) * math.sin(2 * math.pi * u2)
        y = math.sqrt(u1) * math.sin(2 * math.pi * u3)
        z = math.sqrt(u1) * math.cos(2 * math.pi * u3)
        if w < 0:  # q and -q are one rotation; w >= 0 gives angle in [0, pi]
            w, x, y, z = -w, -x, -y, -z
        if max_angle_rad < math.pi:
            s = math.sqrt(x * x + y * y + z * z)
            if s == 0:
                return _quaternion_matrix(1.0, 0.0, 0.0, 0.0)
            half = math.atan2(s, w) * max_angle_rad / math.pi
            k = math.sin(half) / s
            w, x, y, z = math.cos(half), x * k, y * k, z * k
        return _quaternion_matrix(w, x, y, z)

    return st.tuples(unit, unit, unit).map(build)


def _hg(rotation: Matrix, position: Sequence[float]) -> Matrix:
    return [list(rotation[i]) + [float(position[i])] for i in range(3)]


def _check_position_box(position_box: PositionBox) -> list[tuple[float, float]]:
    ranges = _check_box(position_box, "position_box")
    if len(ranges) != 3:
        raise ValueError(f"position_box needs 3 ranges (x, y, z), got {len(ranges)}")
    return ranges


@_memoized
def valid_hg_matrix(
    position_box: PositionBox, max_angle_rad: float = math.pi
) -> SearchStrategy[Matrix]:
    """An HgMatrix: a rotation (see ``valid_rotation``) and a translation in the box."""
    ranges = _check_position_box(position_box)
    position = st.tuples(*(_finite(lo, hi) for lo, hi in ranges))
    return st.builds(_hg, valid_rotation(max_angle_rad), position)


def _matmul(a: Matrix, b: Matrix) -> Matrix:
    return [
        [sum(a[i][k] * b[k][j] for k in range(3)) for j in range(3)] for i in range(3)
    ]


# Scale factors s whose |s² - 1| is at least NON_ORTHONORMAL_MIN_ERROR.
_SCALE_BELOW_MAX = math.sqrt(1 - NON_ORTHONORMAL_MIN_ERROR)
_SCALE_ABOVE_MIN = math.sqrt(1 + NON_ORTHONORMAL_MIN_ERROR)
_SCALE_SPAN = 2.0  # scaled columns stay within [1/2, 2] times unit length
_SHEAR_MAX = 1.0


@_memoized
def invalid_rotation(
    kinds: Collection[InvalidKind] | None = None,
) -> SearchStrategy[Invalid[Matrix]]:
    """3x3 matrices that fail the spec's orthonormality test (MID.FRAME.1, MID.PTP.C.1).

    Each starts from a valid rotation R, then:
    SCALED: one column times s, |s² - 1| >= NON_ORTHONORMAL_MIN_ERROR;
    SHEARED: R · (I + k e_i e_jᵀ), i != j, |k| >= that: det stays 1;
    REFLECTION: one column negated: RᵀR = I, det -1;
    SINGULAR: one column zeroed or a copy of another: det 0 (never all zero);
    NAN / INF: one entry NaN / ±inf.
    """
    rotation = valid_rotation()
    column = st.integers(0, 2)
    entry = st.tuples(st.integers(0, 2), st.integers(0, 2))

    def with_column(r: Matrix, j: int, col: list[float]) -> Matrix:
        return [[col[i] if jj == j else r[i][jj] for jj in range(3)] for i in range(3)]

    def col_of(r: Matrix, j: int) -> list[float]:
        return [r[i][j] for i in range(3)]

    @st.composite
    def scaled(draw: st.DrawFn) -> Invalid[Matrix]:
        r, j = draw(rotation), draw(column)
        s = draw(
            st.one_of(
                _finite(_SCALE_ABOVE_MIN, _SCALE_SPAN),
                _finite(1 / _SCALE_SPAN, _SCALE_BELOW_MAX),
            )
        )
        m = with_column(r, j, [v * s for v in col_of(r, j)])
        return Invalid(InvalidKind.SCALED, m, f"(column {j} times {s})")

    @st.composite
    def sheared(draw: st.DrawFn) -> Invalid[Matrix]:
        r = draw(rotation)
        i, j = draw(
            st.sampled_from([(i, j) for i in range(3) for j in range(3) if i != j])
        )
        k = draw(
            st.one_of(
                _finite(NON_ORTHONORMAL_MIN_ERROR, _SHEAR_MAX),
                _finite(-_SHEAR_MAX, -NON_ORTHONORMAL_MIN_ERROR),
            )
        )
        shear = [[1.0 if a == b else 0.0 for b in range(3)] for a in range(3)]
        shear[i][j] = k
        return Invalid(
            InvalidKind.SHEARED, _matmul(r, shear), f"(shear {k} at [{i}][{j}])"
        )

    @st.composite
    def reflected(draw: st.DrawFn) -> Invalid[Matrix]:
        r, j = draw(rotation), draw(column)
        m = with_column(r, j, [-v for v in col_of(r, j)])
        return Invalid(InvalidKind.REFLECTION, m, f"(column {j} negated)")

    @st.composite
    def singular(draw: st.DrawFn) -> Invalid[Matrix]:
        r, j = draw(rotation), draw(column)
        source = draw(st.sampled_from([None] + [c for c in range(3) if c != j]))
        if source is None:
            m = with_column(r, j, [0.0, 0.0, 0.0])
            return Invalid(InvalidKind.SINGULAR, m, f"(column {j} zero)")
        m = with_column(r, j, col_of(r, source))
        return Invalid(
            InvalidKind.SINGULAR, m, f"(column {j} a copy of column {source})"
        )

    @st.composite
    def bad_entry(draw: st.DrawFn, kind: InvalidKind) -> Invalid[Matrix]:
        r = [list(row) for row in draw(rotation)]
        i, j = draw(entry)
        r[i][j] = (
            math.nan
            if kind is InvalidKind.NAN
            else draw(st.sampled_from([math.inf, -math.inf]))
        )
        return Invalid(kind, r, f"at R[{i}][{j}] ({r[i][j]})")

    table = {
        InvalidKind.SCALED: scaled(),
        InvalidKind.SHEARED: sheared(),
        InvalidKind.REFLECTION: reflected(),
        InvalidKind.SINGULAR: singular(),
        InvalidKind.NAN: bad_entry(InvalidKind.NAN),
        InvalidKind.INF: bad_entry(InvalidKind.INF),
    }
    return _pick(table, kinds, "rotation")


@_memoized
def invalid_hg_matrix(
    position_box: PositionBox, kinds: Collection[InvalidKind] | None = None
) -> SearchStrategy[Invalid[Matrix]]:
    """An HgMatrix whose rotation is not orthonormal (``invalid_rotation``);
    its translation is valid, inside ``position_box``."""
    ranges = _check_position_box(position_box)
    position = st.tuples(*(_finite(lo, hi) for lo, hi in ranges))
    return st.builds(
        lambda bad, p: Invalid(bad.kind, _hg(bad.value, p), bad.detail),
        invalid_rotation(kinds),
        position,
    )


# -- positive values: speeds and times -----------------------------------------

# Everything <= 0 the spec refuses, -0.0 and -inf included (+inf is not <= 0).
_NOT_POSITIVE: SearchStrategy[float] = st.one_of(
    st.sampled_from([0.0, -0.0, -math.inf]),
    st.floats(max_value=0.0, exclude_max=True, allow_nan=False, allow_infinity=False),
)


def _positive_axes(
    upper: Sequence[float], min_fraction: float, what: str
) -> list[SearchStrategy[float]]:
    min_fraction = _check_fraction(min_fraction, "min_fraction")
    values = [_check_positive(u, f"{what} {i}") for i, u in enumerate(upper)]
    if not values:
        raise ValueError(f"{what} has no axis (an arm has at least one)")
    return [_finite(u * min_fraction, u) for u in values]


@_memoized
def valid_positive_seq(
    upper: Sequence[float], min_fraction: float = MIN_SPEED_FRACTION
) -> SearchStrategy[list[float]]:
    """One value per axis in [min_fraction * upper[i], upper[i]] (setMaxSpeedJoint)."""
    return st.tuples(*_positive_axes(upper, min_fraction, "upper axis")).map(list)


@_memoized
def invalid_positive_seq(
    upper: Sequence[float],
    kinds: Collection[InvalidKind] | None = None,
) -> SearchStrategy[Invalid[list[float]]]:
    """DoubleSeq setMaxSpeedJoint refuses (MID.SPEED.3): wrong length, <= 0, NaN.

    Other values are valid (in (0, upper[i]]).
    """
    axes = _positive_axes(upper, MIN_SPEED_FRACTION, "upper axis")
    valid = st.tuples(*axes).map(list)
    table = {
        InvalidKind.WRONG_LENGTH: wrong_length(axes),
        InvalidKind.NOT_POSITIVE: _replace_axis(
            valid, InvalidKind.NOT_POSITIVE, _NOT_POSITIVE
        ),
        InvalidKind.NAN: with_nan(valid),
    }
    return _pick(table, kinds, "DoubleSeq of speeds")


@_memoized
def valid_cartesian_speed(
    upper: tuple[float, float], min_fraction: float = MIN_SPEED_FRACTION
) -> SearchStrategy[tuple[float, float]]:
    """``(translation m/s, rotation rad/s)``, each in [min_fraction * upper, upper]."""
    if len(upper) != 2:
        raise ValueError(f"upper must be (translation, rotation), got {upper!r}")
    trans, rot = _positive_axes(upper, min_fraction, "upper speed")
    return st.tuples(trans, rot)


@_memoized
def invalid_cartesian_speed(
    upper: tuple[float, float], kinds: Collection[InvalidKind] | None = None
) -> SearchStrategy[Invalid[tuple[float, float]]]:
    """CartesianSpeed the spec refuses (MID.SPEED.4): a component <= 0 or NaN.

    The other component is valid (see ``valid_cartesian_speed``).
    """
    valid = valid_cartesian_speed(upper).map(list)
    names = ("translation", "rotation")

    def as_pair(inv: Invalid[list[float]]) -> Invalid[tuple[float, float]]:
        axis = next(i for i, v in enumerate(inv.value) if not (v > 0))
        bad = inv.value[axis]
        return Invalid(
            inv.kind, (inv.value[0], inv.value[1]), f"in {names[axis]} ({bad})"
        )

    table = {
        InvalidKind.NOT_POSITIVE: _replace_axis(
            valid, InvalidKind.NOT_POSITIVE, _NOT_POSITIVE
        ).map(as_pair),
        InvalidKind.NAN: with_nan(valid).map(as_pair),
    }
    return _pick(table, kinds, "CartesianSpeed")


@_memoized
def valid_time_s(lower: float, upper: float) -> SearchStrategy[float]:
    """A time in [lower, upper] s, 0 < lower <= upper (accel times)."""
    lower = _check_positive(lower, "lower")
    upper = _check_positive(upper, "upper")
    if lower > upper:
        raise ValueError(f"lower {lower} > upper {upper}")
    return _finite(lower, upper)


@_memoized
def invalid_time_s(
    kinds: Collection[InvalidKind] | None = None,
) -> SearchStrategy[Invalid[float]]:
    """A time every accel-time setter refuses (MID.ACCEL.1): <= 0 or NaN."""
    table = {
        InvalidKind.NOT_POSITIVE: _NOT_POSITIVE.map(
            lambda v: Invalid(InvalidKind.NOT_POSITIVE, v, f"({v})")
        ),
        InvalidKind.NAN: st.just(Invalid(InvalidKind.NAN, math.nan, "(nan)")),
    }
    return _pick(table, kinds, "time")


@_memoized
def time_below_minimum_s(minimum_s: float) -> SearchStrategy[Invalid[float]]:
    """A positive time below ``minimum_s`` by a clear margin (MID.ACCEL.2).

    In (0, BELOW_MINIMUM_FRACTION * minimum_s].
    """
    minimum_s = _check_positive(minimum_s, "minimum_s")
    below = st.floats(
        0.0, minimum_s * BELOW_MINIMUM_FRACTION, exclude_min=True, allow_nan=False
    )
    return below.map(
        lambda v: Invalid(
            InvalidKind.BELOW_MINIMUM, v, f"({v} s < minimum {minimum_s} s)"
        )
    )


# -- ratios (ULONG percent) -----------------------------------------------------


@_memoized
def valid_speed_ratio() -> SearchStrategy[int]:
    """1..100 percent (setSpeedJoint, setSpeedCartesian); 0 is apart, see
    ``zero_speed_ratio``."""
    return st.integers(1, MAX_RATIO_PERCENT)


@_memoized
def zero_speed_ratio() -> SearchStrategy[int]:
    """0 percent: accepted by the Ruling, VALUE_ERR passes leniently (MID.SPEED.1)."""
    return st.just(0)


@_memoized
def valid_gripper_ratio() -> SearchStrategy[int]:
    """0..100 percent (moveGripper: 0 fully closed, 100 fully open)."""
    return st.integers(0, MAX_RATIO_PERCENT)


@_memoized
def invalid_ratio() -> SearchStrategy[Invalid[int]]:
    """101 .. 2**32-1: above 100 yet a valid ULONG, so the arm, not the ORB,
    must refuse it (MID.SPEED.1, MID.GRIP.1)."""
    return st.integers(MAX_RATIO_PERCENT + 1, ULONG_MAX).map(
        lambda v: Invalid(InvalidKind.ABOVE_100, v, f"({v})")
    )
