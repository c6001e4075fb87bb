"""The spread take (calibration.spread): each module's lever from its base, across the hand."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from calibration import estimate_profile
from calibration.poses import gate
from calibration.session import CalibrationError, PoseSegment
from calibration.simsession import simulate_session
from calibration.spread import estimate_spread_arms
from oolglove.hand.names import CHAINS


def _lever(true, j: int, c: str) -> np.ndarray:
    """The module's lever from its base in the flat pose (x, y): first bone + its position."""
    pos = true.sensor_position(j)
    return np.array([true.geometry.bone_lengths[c][0] + pos[0], pos[1]])


def test_the_spread_gives_each_modules_lever_from_its_base():
    session, sim = simulate_session(seed=0, imu="ideal", realism="follow_model", faces=False,
                                    spread_s=4.0)  # fmt: skip
    true = sim.true_profile
    bias = np.array([m.gyro_bias for m in true.imus])
    est = estimate_spread_arms(session.pose("spread"), bias, None, true.q_segment_sensor())
    assert est.quality.passed and est.quality.figures["chains_used"] == 5, est.quality.line()
    for j, c in enumerate(CHAINS, start=1):
        err = np.abs(est.values[c] - _lever(true, j, c))
        # across (y) what the flex cannot see; along (x) weaker where a finger moves little
        assert err[1] < 2e-4 and err[0] < 1e-3, c
    # a take in which nothing spreads (the flat pose) fails and names what to do
    flat = session.pose("flat")
    still = PoseSegment("spread", flat.t, flat.accel, flat.gyro)
    none = estimate_spread_arms(still, bias, None, true.q_segment_sensor())
    assert not none.quality.passed and not none.values
    assert "did not spread" in none.quality.reason and "spread the fingers" in none.quality.reason
    # the flex take (fingers curling) is not a spread either
    flex = session.pose("flex")
    curl = PoseSegment("spread", flex.t, flex.accel, flex.gyro)
    assert not estimate_spread_arms(curl, bias, None, true.q_segment_sensor()).quality.passed


def test_with_the_spread_the_thumb_cmc_is_found_across_the_hand():
    errs = []
    for seed in (1, 2):
        session, sim = simulate_session(seed=seed, faces=False, shake_s=3.0, spread_s=4.0)
        true = sim.true_profile
        with_spread, report = estimate_profile(session)
        assert with_spread is not None, report.text()
        assert with_spread.quality["spread"] == "pass"
        without = replace(session, segments=[s for s in session.segments if s.name != "spread"])
        without_spread, _ = estimate_profile(without)
        assert "spread" not in without_spread.quality
        errs.append([abs(p.geometry.thumb_cmc[1] - true.geometry.thumb_cmc[1]) * 1e3
                     for p in (with_spread, without_spread)])  # fmt: skip
    errs = np.array(errs)
    assert errs[:, 0].max() < 2.0 and errs[:, 0].mean() < errs[:, 1].mean()


def test_the_flex_gate_checks_the_spread():
    session, _ = simulate_session(seed=0, faces=False, spread_s=4.0)
    acc = {"flat": session.pose("flat"), "vertical": session.pose("vertical")}
    flex = session.pose("flex")
    qs = gate("flex", flex, acc, "right", spread=session.pose("spread"))
    assert all(q.passed for q in qs) and qs[-1].name == "spread"
    flat = session.pose("flat")
    qs = gate("flex", flex, acc, "right", spread=PoseSegment("spread", flat.t, flat.accel,
                                                            flat.gyro))  # fmt: skip
    assert not qs[-1].passed and qs[-1].name == "spread"


def test_bad_input_is_named():
    session, sim = simulate_session(seed=0, imu="ideal", realism="follow_model", faces=False,
                                    spread_s=4.0)  # fmt: skip
    sp = session.pose("spread")
    bias = np.zeros((6, 3))
    with pytest.raises(CalibrationError, match="PoseSegment"):
        estimate_spread_arms("spread", bias, None, sim.true_profile.q_segment_sensor())
    with pytest.raises(CalibrationError, match=r"mounts: expected shape \(6, 4\)"):
        estimate_spread_arms(sp, bias, None, np.zeros((5, 4)))
    short = PoseSegment("spread", sp.t[:10], sp.accel[:10], sp.gyro[:10])
    with pytest.raises(CalibrationError, match="samples"):
        estimate_spread_arms(short, bias, None, sim.true_profile.q_segment_sensor())
