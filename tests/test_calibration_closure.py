"""Closure poses (calibration.closure): the thumb tip on a fingertip constrains the geometry."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.optimize

from calibration.closure import ClosureSD, fit_closure
from calibration.session import CalibrationError
from oolglove.hand.kinematics import HandKinematics
from oolglove.hand.names import CHAINS
from oolglove.profile import HandGeometry

TIP = {"thumb": 4, "index": 8, "middle": 12}


def _closure_q(geom: HandGeometry, finger: str, curl: float, side: str = "right") -> np.ndarray:
    """Joint angles with the thumb tip on ``finger``'s tip: the finger's PIP/DIP from ``curl``,
    the thumb's four joints and the finger's MCP flexion and abduction solved for."""
    kin = HandKinematics(geom, side)
    c = CHAINS.index(finger)

    def q_of(z):
        q = np.zeros(20)
        q[0:4] = z[0:4]
        q[4 * c] = z[4]
        q[4 * c + 1] = z[5]
        q[4 * c + 2] = curl
        q[4 * c + 3] = 0.7 * curl
        return q

    def res(z):
        kp = kin.fk(q_of(z)).keypoints
        return np.concatenate([kp[TIP["thumb"]] - kp[TIP[finger]], 1e-4 * z])

    sol = scipy.optimize.least_squares(res, [0.5, 0.5, 0.5, 0.3, 0.5, 0.0])
    q = q_of(sol.x)
    kp = kin.fk(q).keypoints
    assert np.linalg.norm(kp[TIP["thumb"]] - kp[TIP[finger]]) < 2e-4  # a closure
    return q


def _holds(geom: HandGeometry):
    return [(f, _closure_q(geom, f, curl)) for f in ("index", "middle") for curl in (0.5, 0.9, 1.3)]


def _moved(geom: HandGeometry, d_cmc, d_bone: float = 0.0) -> HandGeometry:
    bones = dict(geom.bone_lengths)
    bones["thumb"] = tuple(np.array(bones["thumb"]) * (1 + d_bone))
    return HandGeometry(geom.mcp_positions, tuple(np.add(geom.thumb_cmc, d_cmc)), bones)


def test_closures_pull_the_thumb_cmc_back_to_the_truth():
    true = HandGeometry.average_adult("right")
    prior = _moved(true, [0.002, -0.006, 0.002], 0.04)
    fit = fit_closure(prior, "right", _holds(true))
    assert fit.quality.passed, fit.quality.line()
    before = np.linalg.norm(np.subtract(prior.thumb_cmc, true.thumb_cmc))
    after = np.linalg.norm(np.subtract(fit.geometry.thumb_cmc, true.thumb_cmc))
    assert before > 0.006 and after < 0.4 * before
    assert fit.quality.figures["gap_fit_rms_mm"] < 1.5
    assert fit.quality.figures["gap_prior_rms_mm"] > 4.0
    assert fit.geometry.mcp_positions["middle"][1:] == (0.0, 0.0)  # H's +x stays the middle's


def test_a_left_hand_works_the_same():
    true = HandGeometry.average_adult("right").mirrored()
    prior = _moved(true, [0.0, 0.006, 0.0])
    holds = [(f, _closure_q(true, f, c, "left")) for f in ("index", "middle") for c in (0.5, 1.1)]
    fit = fit_closure(prior, "left", holds)
    assert fit.quality.passed, fit.quality.line()
    assert np.linalg.norm(np.subtract(fit.geometry.thumb_cmc, true.thumb_cmc)) < 0.003


def test_a_thumb_that_did_not_touch_is_left_out_and_too_few_fail():
    true = HandGeometry.average_adult("right")
    holds = _holds(true)
    apart = np.zeros(20)  # flat hand: the thumb tip is far from every fingertip
    fit = fit_closure(true, "right", [*holds[:1], ("index", apart), ("middle", apart)])
    assert not fit.quality.passed
    assert "did not touch" in fit.quality.reason and "index" in fit.quality.reason
    assert fit.geometry is true  # a failed fit keeps the prior
    ok = fit_closure(true, "right", [*holds, ("middle", apart)])
    assert ok.quality.passed and "not used: middle" in ok.quality.reason
    assert ok.quality.figures["closures"] == len(holds)


def test_inconsistent_holds_fail():
    true = HandGeometry.average_adult("right")
    holds = _holds(true)
    bent = [(f, q + np.where(np.arange(20) % 4 == 2, 0.25 * (k % 2 * 2 - 1), 0.0))
            for k, (f, q) in enumerate(holds)]  # fmt: skip
    fit = fit_closure(true, "right", bent, ClosureSD(max_rms_m=0.002))
    assert not fit.quality.passed and "inconsistent" in fit.quality.reason


def test_bad_input_is_named():
    g = HandGeometry.average_adult("right")
    with pytest.raises(CalibrationError, match="closure finger"):
        fit_closure(g, "right", [("thumb", np.zeros(20))])
    with pytest.raises(CalibrationError, match=r"\(20,\)"):
        fit_closure(g, "right", [("index", np.zeros(19))])
    with pytest.raises(CalibrationError, match="finite"):
        fit_closure(g, "right", [("index", np.full(20, np.nan))])
    with pytest.raises(CalibrationError, match="side"):
        fit_closure(g, "up", [])
    with pytest.raises(CalibrationError, match="HandGeometry"):
        fit_closure({}, "right", [])
