"""oolglove view: the scene, the feeds, the CLI, and the page in headless Chromium."""

from __future__ import annotations

import subprocess
import sys
import time

import numpy as np
import pytest
from mcap.writer import Writer

from oolglove import CalibrationProfile
from oolglove.bus import Publisher, keys
from oolglove.hand.kinematics import HandKinematics
from oolglove.hand.names import JOINT_NAMES, SKELETON_EDGES
from oolglove.messages import GloveStatus, HandStateMessage, Stamper, schema
from oolglove.record.format import PROFILE
from oolglove.record.reader import RecordingError
from oolglove.view import BusFeed, HandViewer, RecordingFeed
from oolglove.view.scene import CHAIN_RGB, bone_colors, keypoint_colors, slot_position
from tests.browser import needs_chromium, pixels_of_colour, screenshot
from tests.bus_fixtures import free_port, session_pair, wait_for


def hand_message(side: str, curl: float = 0.6, t: float = 0.0) -> HandStateMessage:
    """A real hand pose from the hand model: every flexion at ``curl`` rad."""
    q = np.array([curl if ("flex" in n or n.endswith(("pip", "dip", "mcp", "ip"))) else 0.0
                  for n in JOINT_NAMES])  # fmt: skip
    kin = HandKinematics.from_profile(CalibrationProfile.default(side))
    return HandStateMessage(side=side, modules_present=np.ones(6, bool), stream_time_s=t,
                            keypoints=kin.keypoints(q), joint_angles=q,
                            hand_orientation=np.array([1.0, 0, 0, 0]),
                            heading_offsets=np.zeros(5))  # fmt: skip


def test_scene_colours_cover_every_keypoint_and_bone():
    assert keypoint_colors().shape == (21, 3)
    assert bone_colors().shape == (len(SKELETON_EDGES), 2, 3)
    kc = keypoint_colors()
    assert tuple(kc[4]) == CHAIN_RGB["thumb"] and tuple(kc[20]) == CHAIN_RGB["little"]
    assert slot_position("right", "right", [])[1] < 0 < slot_position("left", "left", ["right"])[1]
    assert slot_position("b", "right", ["right"])[1] > slot_position("left", "left", [])[1]


def test_viewer_skips_what_cannot_be_drawn():
    with HandViewer(port=0) as viewer:
        assert viewer.show("right", hand_message("right"))
        bad = hand_message("right")
        object.__setattr__(bad, "keypoints", np.full((21, 3), 5.0))  # 5 m from the wrist
        assert not viewer.show("right", bad)
        right = viewer.gloves()["right"]
        assert right["received"] == 2 and right["skipped"] == 1


def _both_hands_drawn(shot: np.ndarray) -> dict:
    """Per chain colour, its pixel counts on the left and right halves of the scene (below
    the panels, without viser's axes gizmo in the lower left corner)."""
    scene = shot[150:-70, 80:]
    w = scene.shape[1]
    counts = {}
    for chain, rgb in CHAIN_RGB.items():
        mask = pixels_of_colour(scene, rgb)
        counts[chain] = (int(mask[:, : w // 2].sum()), int(mask[:, w // 2 :].sum()))
    return counts


@needs_chromium
def test_page_shows_both_hands_in_headless_chromium(tmp_path):
    with HandViewer(port=0) as viewer:
        empty = _both_hands_drawn(screenshot(viewer.url, tmp_path / "empty.png"))
        viewer.show("right", hand_message("right", 0.3))
        viewer.show("left", hand_message("left", 0.9))
        viewer.show_status("right", GloveStatus(side="right", health="ok", sample_rate_hz=200.0))
        assert wait_for(lambda: all(g["drawn"] for g in viewer.gloves().values()))
        # a loaded machine may take the page longer than one virtual-time budget to connect
        for attempt in range(3):
            drawn = _both_hands_drawn(screenshot(viewer.url, tmp_path / f"hands{attempt}.png"))
            if all(min(c) > 40 for c in drawn.values()):
                break
    for chain in CHAIN_RGB:
        assert sum(empty[chain]) < 10, f"{chain} colour on the empty page"
        # each hand draws each finger: its colour appears on both halves of the picture
        assert min(drawn[chain]) > 40, (chain, drawn[chain])


def test_bus_feed_draws_each_glove_and_counts_malformed():
    with session_pair() as (a, b, _), HandViewer(port=0) as viewer:
        feed = BusFeed(b, viewer)
        right = Publisher(a, keys.keypoints("right"))
        left = Publisher(a, keys.keypoints("left"))

        def both_seen():
            right.publish(hand_message("right"))
            left.publish(hand_message("left"))
            return len(viewer.gloves()) == 2

        assert wait_for(both_seen)
        a.declare_publisher(keys.keypoints("right")).put(b"OG\x02\x01garbage")
        assert wait_for(lambda: feed.stats()["rejected"] >= 1)
        gloves = viewer.gloves()
        assert gloves["right"]["side"] == "right" and gloves["left"]["side"] == "left"
        assert wait_for(lambda: viewer.gloves()["right"]["drawn"] > 0)
        feed.close()


def _write_recording(path, n=60, rate_hz=100.0):
    stamper = Stamper()
    t0 = time.time_ns()
    with path.open("wb") as f:
        w = Writer(f)
        w.start(profile=PROFILE, library="test")
        name, enc, data = schema(HandStateMessage)
        sid = w.register_schema(name=name, encoding=enc, data=data)
        cid = w.register_channel(topic=keys.keypoints("right"), message_encoding="oolglove",
                                 schema_id=sid)  # fmt: skip
        for i in range(n):
            payload = stamper.encode(hand_message("right", 0.01 * i, i / rate_hz))
            t = t0 + int(i * 1e9 / rate_hz)
            w.add_message(channel_id=cid, log_time=t, publish_time=t, data=payload)
        w.finish()


def test_recording_feed_plays_every_hand_state(tmp_path):
    rec = tmp_path / "s.mcap"
    _write_recording(rec, n=60)
    with HandViewer(port=0) as viewer:
        feed = RecordingFeed(rec, viewer, speed=20.0)
        assert feed.wait(10)
        assert feed.shown == 60 and feed.rejected == 0
        assert viewer.gloves()["right"]["received"] == 60
    junk = tmp_path / "junk.mcap"
    junk.write_bytes(b"\x89MCAP0\r\n" + bytes(100))
    with HandViewer(port=0) as viewer, pytest.raises(RecordingError, match=r"junk\.mcap"):
        RecordingFeed(junk, viewer)


def test_cli_view_plays_a_recording_and_rejects_bad_arguments(tmp_path):
    rec = tmp_path / "s.mcap"
    _write_recording(rec, n=30)
    port = free_port()
    r = subprocess.run([sys.executable, "-m", "oolglove.cli.main", "view", "--recording",
                        str(rec), "--port", str(port), "--duration", "1", "--speed", "10"],
                       capture_output=True, text=True, timeout=60)  # fmt: skip
    assert r.returncode == 0, r.stderr
    assert f"http://127.0.0.1:{port}" in r.stdout
    assert "30 hand states" in r.stdout
    for args, text in ((["--recording", str(tmp_path / "none.mcap")], "none.mcap"),
                       (["--speed", "0"], "speed")):  # fmt: skip
        r = subprocess.run([sys.executable, "-m", "oolglove.cli.main", "view", *args,
                            "--port", str(free_port())],
                           capture_output=True, text=True, timeout=60)  # fmt: skip
        assert r.returncode == 2, (args, r.stdout, r.stderr)
        assert text in r.stderr and "Traceback" not in r.stderr
