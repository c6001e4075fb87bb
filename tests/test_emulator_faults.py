"""FrameFaults: seeded link faults on encoded frames."""

from __future__ import annotations

import pytest

from firmware_protocol import ImuSample, StreamDecoder, encode
from oolglove.emulator.faults import FaultConfig, FrameFaults

pytestmark = pytest.mark.timeout(30)


def frames(n: int) -> list[bytes]:
    return [
        encode(ImuSample(timestamp_us=1000 * i, side=1, status=(1,) * 6, seq=i)) for i in range(n)
    ]


def run(config: FaultConfig, n: int = 2000) -> tuple[bytes, FrameFaults]:
    f = FrameFaults(config)
    out = b"".join(b"".join(f.apply(fr)) for fr in frames(n)) + b"".join(f.flush())
    return out, f


def test_no_faults_is_identity():
    out, f = run(FaultConfig(), 10)
    assert out == b"".join(frames(10)) and f.counters.frames_in == 10


def test_seeded_and_deterministic():
    cfg = FaultConfig(drop=0.1, corrupt=0.1, delete=0.1, duplicate=0.1, reorder=0.1, seed=5)
    assert run(cfg)[0] == run(cfg)[0]
    assert run(cfg)[0] != run(FaultConfig(drop=0.1, corrupt=0.1, seed=6))[0]


@pytest.mark.parametrize(
    "name, counter",
    [
        ("drop", "dropped"),
        ("corrupt", "corrupted"),
        ("delete", "deleted"),
        ("duplicate", "duplicated"),
        ("reorder", "reordered"),
    ],
)
def test_each_fault_happens_at_its_rate_and_the_decoder_sees_it(name, counter):
    out, f = run(FaultConfig(**{name: 0.1}, seed=1))
    assert 130 <= getattr(f.counters, counter) <= 270
    dec = StreamDecoder()
    msgs = dec.feed(out)
    c = dec.counters
    originals = {
        m.seq: m
        for m in (
            ImuSample(timestamp_us=1000 * i, side=1, status=(1,) * 6, seq=i) for i in range(2000)
        )
    }
    assert all(originals[m.seq] == m for m in msgs)  # nothing corrupted gets through
    if name == "drop":
        assert c.frames_lost == f.counters.dropped
    elif name == "duplicate":
        assert c.duplicates == f.counters.duplicated
    elif name == "reorder":
        assert c.out_of_order == f.counters.reordered
    else:
        assert c.crc_errors + c.framing_errors > 0.9 * getattr(f.counters, counter)


def test_bad_probabilities_are_refused():
    with pytest.raises(ValueError, match="drop"):
        FaultConfig(drop=1.5)
    with pytest.raises(ValueError, match="jitter"):
        FaultConfig(jitter_ms=-1)
