"""Golden vectors: the checked-in file is current, and the Python codec reproduces it."""

from __future__ import annotations

import pytest
from cobs import cobs
from crc32c import crc32c
from hypothesis import given, settings
from hypothesis import strategies as st

import firmware_protocol as fp
from firmware_protocol import vectors
from firmware_protocol.spec import load_spec

GOLDEN = vectors.load()
ERROR_CLASSES = {
    "framing": fp.FramingError,
    "crc": fp.CrcError,
    "version": fp.VersionError,
    "unknown_type": fp.UnknownMessageType,
    "length": fp.PayloadLengthError,
    "field_value": fp.FieldValueError,
}
COUNTERS = {
    "framing": "framing_errors",
    "crc": "crc_errors",
    "version": "version_errors",
    "unknown_type": "unknown_type",
    "length": "length_errors",
    "field_value": "field_errors",
}


def message_of(vector: dict) -> fp.Message:
    """The Python message a positive vector describes."""
    cls = fp.MESSAGE_BY_TYPE[vector["msg_type"]]
    fields = {k: tuple(v) if isinstance(v, list) else v for k, v in vector["fields"].items()}
    return cls(**fields, seq=vector["seq"])


def test_golden_file_is_up_to_date():
    assert vectors.OUTPUT.read_text() == vectors.dumps(vectors.build()), (
        "run `python -m firmware_protocol.vectors` after editing spec.toml or vectors.py"
    )


def test_vectors_cover_every_message_type_and_edge():
    spec = load_spec()
    assert {v["message"] for v in GOLDEN["vectors"]} == {m.name for m in spec.messages}
    seqs = {v["seq"] for v in GOLDEN["vectors"]}
    assert {0, 65535} <= seqs
    frames = [bytes.fromhex(v["frame_hex"]) for v in GOLDEN["vectors"]]
    # payloads with zero bytes that COBS must stuff, one of them all zero
    payloads = [vectors.ref_cobs_decode(f[:-1])[4:-4] for f in frames]
    assert any(p and 0 in p for p in payloads)
    assert any(len(p) == 83 and not any(p) for p in payloads)
    full = next(v for v in GOLDEN["vectors"] if v["name"] == "imu_sample_full_scale")
    assert -32768 in full["fields"]["accel"] and 32767 in full["fields"]["accel"]
    assert {v["error"] for v in GOLDEN["negative"]} == set(vectors.ERRORS)


def test_reference_crc_check_value():
    check = GOLDEN["crc32c_check"]
    assert check["crc"] == 0xE3069283
    assert vectors.ref_crc32c(bytes.fromhex(check["input_hex"])) == check["crc"]


@pytest.mark.parametrize("vector", GOLDEN["vectors"], ids=lambda v: v["name"])
def test_python_encodes_golden_vector(vector):
    assert fp.encode(message_of(vector)).hex() == vector["frame_hex"]


@pytest.mark.parametrize("vector", GOLDEN["vectors"], ids=lambda v: v["name"])
def test_python_decodes_golden_vector(vector):
    frame = bytes.fromhex(vector["frame_hex"])
    msg = fp.decode_frame(frame)
    assert msg == message_of(vector)
    assert vector["message"] == msg.NAME
    assert fp.StreamDecoder(direction=None).feed(frame) == [msg]


@pytest.mark.parametrize("vector", GOLDEN["negative"], ids=lambda v: v["name"])
def test_python_rejects_negative_vector(vector):
    frame = bytes.fromhex(vector["frame_hex"])
    with pytest.raises(ERROR_CLASSES[vector["error"]]):
        fp.decode_frame(frame)
    decoder = fp.StreamDecoder(direction=None)
    assert decoder.feed(frame) == []
    assert getattr(decoder.counters, COUNTERS[vector["error"]]) == 1
    assert decoder.counters.bad_frames == 1


@settings(max_examples=200, deadline=None)
@given(st.binary(max_size=800))
def test_reference_encoder_matches_libraries(data):
    """The independent oracle in vectors.py agrees with the `cobs` and `crc32c` packages."""
    assert vectors.ref_cobs_encode(data) == cobs.encode(data)
    assert vectors.ref_cobs_decode(cobs.encode(data)) == data
    assert vectors.ref_crc32c(data) == crc32c(data)
