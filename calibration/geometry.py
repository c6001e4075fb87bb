"""Hand geometry (bone lengths, MCP and thumb CMC positions) from a few ruler measurements.

The skeleton is :meth:`oolglove.profile.HandGeometry.average_adult` (hand length 0.191 m:
middle MCP x 0.095 m plus the middle finger's bones 0.046 + 0.028 + 0.022 m; MCP centre
span index-to-little 0.060 m), scaled so that its proportions follow the measured hand:

* everything along the hand (x in H, every bone length, z) by ``hand_length / 0.191``;
* the MCP and thumb CMC positions across the hand (y in H) by ``hand_breadth /
  REFERENCE_BREADTH``, the average adult hand breadth at the metacarpal heads that goes with
  the skeleton's 0.060 m MCP centre span;
* a chain whose length the user measured (knuckle to fingertip, the sum of its three bones)
  has its three bones scaled to that sum, keeping their proportions;
* with the palm length measured (wrist crease to the middle finger's knuckle) the along-hand
  scale is split in two: the middle MCP's x is the inverse-variance mean of the measured
  palm (``PRIOR_SD.palm_m``) and the scaled skeleton's (``PRIOR_SD.mcp_m``, a person's own
  proportions), every base's x (MCPs, thumb CMC) scales with it, every bone by what the
  hand length leaves for the middle finger; z keeps ``hand_length / 0.191``. (The lever-arm
  fit takes the palm as an observation instead, on the palm-free prior.)

Sources of the reference dimensions (checked against the reports' catalogue entries, not
re-derived; treat the numbers as approximate): the US Army hand surveys of 1987-88, T. M.
Greiner, "Hand Anthropometry of U.S. Army Personnel", technical report NATICK/TR-92/011
(1991; DTIC ADA244533; 1,304 women and 1,003 men), which gives men's hand length about
194 mm and hand breadth about 90 mm, women's roughly a centimetre less in both; and the main
survey, C. C. Gordon et al., "1988 Anthropometric Survey of U.S. Army Personnel: Methods and
Summary Statistics", NATICK/TR-89/044 (1989). The skeleton's 0.191 m and 0.086 m sit between
the men's and women's means (a pooled adult, not a published pooled figure). The phalanx
proportions within each finger (middle finger proximal : middle : distal = 1 : 0.61 : 0.48)
are of the order reported for adult hands, e.g. A. Buryanov and V. Kotiuk, "Proportions of
hand segments", Int. J. Morphol. 28(3) (2010), doi:10.4067/S0717-95022010000300015; they are
kept from the skeleton, not taken from that paper. Scaling by two measured dimensions leaves
each person's own proportions out: bone length errors of a few millimetres and MCP position
errors remain (tools/bench_calibration.py), which measured finger lengths reduce only a
little (the MCP positions dominate the keypoint error).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from calibration.session import CalibrationError, HandMeasurements, Quality
from oolglove.hand.names import CHAINS, FINGERS
from oolglove.profile import HandGeometry, ProfileError

#: Hand length (m) of the average adult skeleton (wrist to the middle fingertip).
REFERENCE_LENGTH = 0.191
#: Palm length (m) of the skeleton: wrist to the middle finger's MCP (its x in H).
REFERENCE_PALM = 0.095
#: Hand breadth (m) at the metacarpal heads that goes with the skeleton (see the docstring;
#: between the surveys' men's ~90 mm and women's ~80 mm means).
REFERENCE_BREADTH = 0.086
#: Accepted measurements, metres (outside them the input is taken for a unit mistake).
LENGTH_RANGE = (0.12, 0.26)
BREADTH_RANGE = (0.05, 0.13)
FINGER_RANGE = (0.03, 0.14)
PALM_RANGE = (0.06, 0.14)
#: Plausible breadth / length ratio (adult hands: about 0.40-0.50).
RATIO_RANGE = (0.33, 0.60)
#: Plausible palm / hand length ratio (the skeleton's 0.095 / 0.191 = 0.50; the middle
#: finger is 40-55 % of the hand length in adults).
PALM_RATIO_RANGE = (0.42, 0.62)


@dataclass(frozen=True)
class PriorSD:
    """The stated uncertainty (1 sigma) of the measurement-based geometry, the prior of the
    lever-arm fit (:mod:`calibration.leverarm`). Metres unless a fraction: ``mcp_m`` each
    MCP coordinate (a person's own proportions around the scaled skeleton), ``cmc_m`` the
    thumb CMC, ``bone_frac`` each bone length (fraction of it), ``sensor_m`` a finger
    module's position on its segment (glove fit), ``hand_sensor_m`` the hand module's,
    ``length_m`` a ruler measurement (hand or finger length), ``palm_m`` the palm length
    (wrist crease to a knuckle whose joint centre is under the skin), ``model_floor_m``
    added to each lever arm's standard error (mounts, a hand not exactly flat),
    ``max_innovation`` a lever arm further from the prior than this (sigma) is not used,
    ``max_pose_deg`` nor is a module whose orientation relative to the hand module during
    the shake is this far from the flat pose's (a bent finger, a loose module). The MCPs'
    6 mm and the thumb CMC's 20 mm come from the recorded real hands of
    ../shared/data/handmotion: their finger MCPs sit 2-12 mm from the scaled skeleton's per
    axis (the skeleton has no metacarpal arch: every MCP at z = 0, where the recordings'
    index and little MCPs are 7.7 mm lower), their thumb CMCs 10-47 mm (mostly across the
    hand). With the earlier 3 mm and 10 mm the fit pulled those hands' bases toward the
    skeleton, and through the middle MCP (fixed on H's x axis) moved every other base with
    the hand module: 1.5-3 mm on every recorded hand (tools/bench_calibration.py)."""

    mcp_m: float = 0.006
    cmc_m: float = 0.020
    bone_frac: float = 0.06
    sensor_m: float = 0.003
    hand_sensor_m: float = 0.004
    length_m: float = 0.003
    palm_m: float = 0.003
    model_floor_m: float = 0.0007
    max_innovation: float = 6.0
    max_pose_deg: float = 6.0


PRIOR_SD = PriorSD()


@dataclass(frozen=True)
class GeometryEstimate:
    geometry: HandGeometry
    quality: Quality


def _check(v: float, lo: float, hi: float, name: str) -> float:
    try:
        v = float(v)
    except (TypeError, ValueError):
        raise CalibrationError(f"{name}: expected a number in metres, got {v!r}") from None
    if not np.isfinite(v) or not lo <= v <= hi:
        raise CalibrationError(
            f"{name}: {v!r} m is outside {lo}..{hi} m; measurements are in metres (is it in "
            f"mm or cm?)"
        )
    return v


def estimate_geometry(m: HandMeasurements, side: str = "right") -> GeometryEstimate:
    """A validated :class:`HandGeometry` for the measurements (see the module docstring)."""
    if not isinstance(m, HandMeasurements):
        raise CalibrationError(f"measurements: expected HandMeasurements, got {m!r}")
    length = _check(m.hand_length, *LENGTH_RANGE, "hand_length")
    breadth = _check(m.hand_breadth, *BREADTH_RANGE, "hand_breadth")
    for c in m.finger_lengths:
        if c not in CHAINS:
            raise CalibrationError(f"finger_lengths: unknown chain {c!r} (known: {CHAINS})")
    fingers = {
        c: _check(v, *FINGER_RANGE, f"finger_lengths.{c}") for c, v in m.finger_lengths.items()
    }
    palm = None if m.palm_length is None else _check(m.palm_length, *PALM_RANGE, "palm_length")
    if palm is not None and palm > length - FINGER_RANGE[0]:
        raise CalibrationError(
            f"palm_length: {palm:g} m is not shorter than the hand length {length:g} m by a "
            f"finger; the palm is from the wrist crease to the middle finger's knuckle"
        )
    ref = HandGeometry.average_adult("right")
    sx, sy = length / REFERENCE_LENGTH, breadth / REFERENCE_BREADTH
    px, bx = sx, sx  # along the hand: the bases' x and the bones
    if palm is not None:
        w = PRIOR_SD.mcp_m**2 / (PRIOR_SD.mcp_m**2 + PRIOR_SD.palm_m**2)
        x_mid = w * palm + (1.0 - w) * REFERENCE_PALM * sx
        px = x_mid / REFERENCE_PALM
        bx = (length - x_mid) / (REFERENCE_LENGTH - REFERENCE_PALM)
    scale = np.array([px, sy, sx])
    mcp = {f: tuple(np.array(ref.mcp_positions[f]) * scale) for f in FINGERS}
    cmc = tuple(np.array(ref.thumb_cmc) * scale)
    bones = {}
    for c in CHAINS:
        b = np.array(ref.bone_lengths[c]) * bx
        if c in fingers:
            b = b * fingers[c] / b.sum()
        bones[c] = tuple(b)
    try:
        g = HandGeometry(mcp, cmc, bones)
    except ProfileError as e:
        raise CalibrationError(f"measurements give an impossible hand: {e}") from e
    if side == "left":
        g = g.mirrored()
    elif side != "right":
        raise CalibrationError(f"side: expected 'right' or 'left', got {side!r}")
    ratio = breadth / length
    figs = {"length_scale": sx, "breadth_scale": sy, "breadth_over_length": ratio}
    reasons = []
    if not RATIO_RANGE[0] <= ratio <= RATIO_RANGE[1]:
        reasons.append(
            f"breadth / length {ratio:.2f} is outside {RATIO_RANGE}: "
            f"re-measure (breadth across the knuckles, thumb excluded)"
        )
    if palm is not None:
        figs["palm_over_length"] = palm / length
        if not PALM_RATIO_RANGE[0] <= palm / length <= PALM_RATIO_RANGE[1]:
            reasons.append(
                f"palm / length {palm / length:.2f} is outside {PALM_RATIO_RANGE}: re-measure "
                f"(palm: wrist crease to the middle finger's knuckle, finger flexed 90 deg)"
            )
    ok = not reasons
    reason = "; ".join(reasons)
    return GeometryEstimate(g, Quality("geometry", ok, figs, reason))
