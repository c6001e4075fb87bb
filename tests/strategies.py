"""Hypothesis strategies shared by the protocol tests: valid message instances, from the spec."""

from __future__ import annotations

from hypothesis import strategies as st

import firmware_protocol as fp
from firmware_protocol.spec import load_spec


def message_strategy(cls, *, edges: bool = False):
    """A hypothesis strategy producing valid instances of a generated message class.

    edges: also draw each integer field's limits and 0, and seq 0 and 0xFFFF, often.
    """
    spec = load_spec()
    mspec = next(m for m in spec.messages if m.id == cls.MSG_TYPE)
    kwargs = {}
    for f in mspec.fields:
        lo, hi = f.limits
        if f.enum:
            scalar = st.sampled_from(sorted(spec.enums[f.enum].values.values()))
        elif edges:
            scalar = st.one_of(st.integers(lo, hi), st.sampled_from([lo, hi, 0]))
        else:
            scalar = st.integers(lo, hi)
        kwargs[f.name] = st.tuples(*[scalar] * f.count) if f.count > 1 else scalar
    seq = st.integers(0, 0xFFFF)
    kwargs["seq"] = st.one_of(seq, st.sampled_from([0, 0xFFFF])) if edges else seq
    return st.builds(cls, **kwargs)


def any_message_strategy(*, edges: bool = False):
    """Any message type, as `message_strategy`."""
    return st.one_of(*[message_strategy(c, edges=edges) for c in fp.MESSAGE_CLASSES])


any_message = any_message_strategy()
