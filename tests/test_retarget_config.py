"""Retargeting config files: the shipped ones load, and every mistake is a ConfigError naming
the file, the key and what was expected (no placo needed)."""

from __future__ import annotations

import re
import tomllib

import pytest

from oolglove.retarget.config import (
    ROBOTS_DIR,
    ConfigError,
    load_config,
    resolve_description,
    shipped_configs,
)

SHIPPED = ROBOTS_DIR / "oolglove_hand_right.toml"


def test_shipped_configs_load():
    assert {"oolglove_hand_right", "oolglove_hand_left", "wuji_hand_right"} <= set(
        shipped_configs()
    )
    for name in ("oolglove_hand_right", "oolglove_hand_left"):
        cfg = load_config(name)
        assert cfg.side == name.rsplit("_", 1)[1]
        assert len(cfg.joints) == 20 and all(j.startswith(cfg.side) for j in cfg.joints)
        assert cfg.description == ROBOTS_DIR / f"{name}.urdf"
        assert len(cfg.fingertips) == 5 and len(cfg.pinches) == 4 and cfg.collision.enabled


def test_wuji_config_finds_its_description_in_the_robot_path(tmp_path, monkeypatch):
    monkeypatch.delenv("OOLGLOVE_ROBOT_PATH", raising=False)
    with pytest.raises(ConfigError, match=r"wuji_hand/urdf/right\.urdf' not found .*"):
        load_config("wuji_hand_right")
    (tmp_path / "wuji_hand" / "urdf").mkdir(parents=True)
    (tmp_path / "wuji_hand" / "urdf" / "right.urdf").write_text("<robot name='w'/>")
    monkeypatch.setenv("OOLGLOVE_ROBOT_PATH", str(tmp_path))
    assert load_config("wuji_hand_right").description == tmp_path / "wuji_hand/urdf/right.urdf"


def _write(tmp_path, text: str):
    p = tmp_path / "hand.toml"
    p.write_text(text)
    (tmp_path / "oolglove_hand_right.urdf").write_text("<robot name='x'/>")
    return p


def _sub(old: str, new: str, count: int = 1):
    return lambda t: t.replace(old, new, count)


BASE = SHIPPED.read_text()
CASES = [
    (_sub('format = "oolglove.retarget"', 'format = "x"'), "format: expected 'oolglove.retarget'"),
    (_sub("version = 1", "version = 7"), "version: this oolglove reads version 1, got 7"),
    (_sub('side = "right"', 'side = "both"'), "side: expected 'left' or 'right', got 'both'"),
    (_sub('side = "right"\n', ""), "side: missing (required)"),
    (_sub("keypoint = 8", "keypoint = 23"), "mapping.fingertip[1].keypoint: expected a keypoint"),
    (_sub("keypoint = 8", 'keypoint = "8"'), "mapping.fingertip[1].keypoint: expected an integer"),
    (_sub("= 300.0", "= -1"), "mapping.fingertip[0].weight: expected a finite number"),
    (_sub("scale = 0.92", "scale = 0"), "mapping.scale: expected a finite number in (0.0, 10.0]"),
    (_sub("scale = 0.92", "scael = 0.9"), "mapping: unknown key(s) scael"),
    (_sub("rotation_rpy_deg = [0.0, -90.0, 0.0]", "rotation_rpy_deg = [0, 90]"),
     "mapping.rotation_rpy_deg: expected 3 numbers"),
    (_sub("full_m = 0.02", "full_m = 0.05"), "mapping.pinch[0].full_m: must be below engage_m"),
    (_sub('kind = "one_euro"', 'kind = "kalman"'), "filter.kind: expected one of one_euro"),
    (_sub("iterations = 2", "iterations = 0"), "solver.iterations: expected a finite number in"),
    (_sub("[solver]\n", "[solver]\nposture = { nope = 0.1 }\n"),
     "solver.posture.nope: not one of robot.joints"),
    (_sub('  "right_finger1_joint2",\n', '  "right_finger1_joint1",\n'),
     "robot.joints: duplicate joint name(s) right_finger1_joint1"),
    (_sub('description = "oolglove_hand_right.urdf"', 'description = "hand.stl"'),
     "robot.description: expected a .urdf or .xml (MJCF) file"),
    (_sub('description = "oolglove_hand_right.urdf"', 'description = "gone.urdf"'),
     "robot.description: 'gone.urdf' not found"),
    (_sub('["right_finger1_link3", "right_finger2_link2"]', '["right_finger1_link3", "palm"]'),
     "collision.pairs[0]: 'palm' has no [[collision.capsule]]"),
    (_sub("radius = 0.0078", "radius = 0"), "collision.capsule[0].radius"),
    (_sub("[collision]\n", "[collision]\ncolour = 1\n"), "collision: unknown key(s) colour"),
    (lambda t: t + "\n[extra]\nx = 1\n", "(top level): unknown key(s) extra"),
    (lambda t: t.replace("[[mapping.fingertip]]", "[[mapping.fingertipp]]", 1),
     "mapping: unknown key(s) fingertipp"),
    (lambda t: t + "\nweight = = 2\n", "hand.toml: not valid TOML"),
]  # fmt: skip


@pytest.mark.parametrize("mutate, needle", CASES, ids=[c[1][:40] for c in CASES])
def test_errors_name_the_file_and_key(tmp_path, mutate, needle):
    text = mutate(BASE)
    assert text != BASE
    with pytest.raises(ConfigError) as e:
        load_config(_write(tmp_path, text))
    msg = str(e.value)
    assert msg.startswith("hand.toml: "), msg
    assert needle in msg, msg


def test_unreadable_files(tmp_path):
    with pytest.raises(ConfigError, match="cannot read"):
        load_config(tmp_path / "missing.toml")
    p = tmp_path / "bin.toml"
    p.write_bytes(b"\xff\xfe\x00")
    with pytest.raises(ConfigError, match="cannot read"):
        load_config(p)


def test_description_lookup_order(tmp_path):
    a, b = tmp_path / "a", tmp_path / "b"
    for d in (a, b):
        d.mkdir()
        (d / "h.urdf").write_text("<robot/>")
    assert resolve_description("h.urdf", None, [a, b]) == (a / "h.urdf").resolve()
    assert resolve_description("h.urdf", b, [a]) == (b / "h.urdf").resolve()
    with pytest.raises(ConfigError, match=re.escape(f"tried {tmp_path / 'c' / 'h.urdf'}")):
        resolve_description("h.urdf", None, [tmp_path / "c"])


def test_the_documented_example_keys_are_the_real_ones():
    """The module docstring's example is a valid config (keys and types)."""
    from oolglove.retarget import config

    doc = config.__doc__
    example = doc[doc.index('    format = "oolglove.retarget"') :]
    lines = [ln[4:] for ln in example.splitlines()]
    text = "\n".join(ln.split("  #")[0].rstrip() for ln in lines)
    text = text.replace('"right_finger1_joint1", ...', '"right_finger1_joint1"')
    text = text.replace('"right_finger2_link4"], ...]', '"right_finger2_link4"]]')
    text = text.replace(
        '"right_finger1_link4", "right_finger2_link4"]',
        '"right_finger2_link4", "right_finger2_link4"]',
    )
    data = tomllib.loads(text)
    assert data["format"] == "oolglove.retarget"
    cfg = config._parse(data, "doc", ROBOTS_DIR, [ROBOTS_DIR])
    assert cfg["side"] == "right" and cfg["collision"].enabled
