"""URL registry: schemes, factories, options, and specific errors for bad URLs."""

from __future__ import annotations

import pytest

from oolglove.transport import (
    BadUrl,
    Transport,
    create_transport,
    open_transport,
    parse_url,
    register_scheme,
    schemes,
)
from oolglove.transport.registry import Options

pytestmark = pytest.mark.timeout(30)


def test_parse_url():
    u = parse_url("serial:///dev/ttyACM0?baud=115200&x=1")
    assert (u.scheme, u.target, u.params) == (
        "serial",
        "/dev/ttyACM0",
        {"baud": "115200", "x": "1"},
    )
    assert parse_url("SIM://right").scheme == "sim"
    assert parse_url("can://virtual/bus%201").target == "virtual/bus 1"


@pytest.mark.parametrize(
    "url, match",
    [
        ("", "empty transport URL"),
        ("/dev/ttyACM0", r"no scheme.*serial:///dev/ttyACM0"),
        ("right", "no scheme"),
        ("://x", "missing scheme"),
        ("bogus://x", "unknown transport scheme 'bogus'; known: .*serial.*sim"),
        ("serial://", "needs a device path"),
        ("serial:///dev/null?baud=fast", "baud='fast' is not an integer"),
        ("serial:///dev/null?speed=1", r"unknown option\(s\) speed for serial://"),
        ("sim://middle", "side must be 'right' or 'left'"),
        ("sim://right?rate=5000", r"rate=5000: must be an integer in 50\.\.1000"),
        ("sim://right?drop=2", r"drop=2: must be a number in 0\.\.1$"),
        ("replay:///no/file?speed=-1", r"speed=-1: must be a number >= 0$"),
        ("sim://right?side=left", r"two different sides .* write sim://left"),
        ("sim://?side=middle", "side must be 'right' or 'left', not 'middle'"),
        ("sim://right?unplug-after=1&unplug_after=2", "unplug_after given twice"),
        ("slcan:///dev/x?node=99", r"node=99: must be an integer in 0\.\.15"),
        ("sim://right?device=nope", "no simulated device registered as 'nope'"),
        ("sim://right?motion=dance", "motion must be one of rest, still"),
        ("sim://right?procedure=sensors", "procedure only means something with motion=autopilot"),
        ("sim://right?motion=autopilot&procedure=cats", "expected one of person, sensors"),
        ("replay:///no/such/file.oolraw", "no such capture file"),
        ("replay://", "needs a file"),
    ],
)
def test_bad_urls_get_specific_errors(url, match):
    with pytest.raises(BadUrl, match=match):
        create_transport(url)


def test_bad_url_is_a_value_error_too():
    with pytest.raises(ValueError):
        create_transport("bogus://x")


def test_the_autopilot_procedure_is_chosen_by_the_url():
    person = create_transport("sim://right?motion=autopilot")
    sensors = create_transport("sim://right?motion=autopilot&procedure=sensors")
    assert person.device.core.motion.procedure == "person"
    assert sensors.device.core.motion.procedure == "sensors"


def test_keyword_options_override_the_query():
    t = create_transport("sim://left?rate=500", rate=1000, ping_interval_s=0.0)
    assert t.device.core.config.rate_hz == 1000 and t.ping_interval_s == 0.0
    assert t.device.core.config.side == 0


class _Dummy(Transport):
    scheme = "dummy"

    def __init__(self, target, **kw):
        super().__init__(**kw)
        self.target = target

    def _connect(self):
        pass

    def _disconnect(self):
        pass

    def _read_messages(self, timeout_s):
        return []

    def _write_message(self, message):
        pass


def _dummy_factory(url, **options):
    opts = Options(url, options)
    common = opts.common()
    opts.finish()
    return _Dummy(url.target, **common)


def test_register_scheme():
    register_scheme("dummy", _dummy_factory)
    register_scheme("dummy", _dummy_factory)  # same factory again is fine
    with pytest.raises(ValueError, match="already registered"):
        register_scheme("dummy", lambda url, **o: None)
    assert "dummy" in schemes()
    with open_transport("dummy://thing?threaded=0") as t:
        assert isinstance(t, _Dummy) and t.target == "thing" and not t.threaded
    with pytest.raises(BadUrl, match="threaded='maybe' is not a boolean"):
        create_transport("dummy://x?threaded=maybe")
