"""Host <-> device time sync: map the glove's u32 microsecond clock onto the host clock.

The glove stamps every ``imu_sample`` with ``timestamp_us``, a u32 device clock in
microseconds that wraps every 2**32 us (71.6 min). `TimeSync` turns those stamps into host
seconds so every decoded sample can carry both a device and a host timestamp::

    sync = TimeSync()
    # ping/pong (preferred): host clock just before sending `ping` and just after `pong`
    sync.add_ping(host_send_s, host_recv_s, pong.device_time_us)
    # every sample (optional, one-way; the only source when pings go unanswered)
    sync.add_sample_arrival(received.host_time, sample.timestamp_us)
    host_s = sync.to_host(sample.timestamp_us)

Model, per epoch (one device power cycle)::

    host_s = h0 + x + c + m * (x - xr),   x = (unwrap(device_time_us) - d0) * 1e-6

``d0``/``h0`` are the epoch's first observation (unwrapped device us / host s); the offset
``c`` (s) and slope ``m`` (host seconds per device second, minus 1) are fitted over the last
``window_s`` device seconds:

- ping/pong exchanges: the device time belongs to the midpoint of send and receive (error at
  most RTT/2, the path asymmetry). Only the lowest-RTT ``ping_keep_fraction`` of the window's
  exchanges enter a weighted least-squares line (weight 1/(rtt - rtt_min + ping_noise_s)**2),
  followed by one pass rejecting residual outliers; delayed exchanges (queued frames, USB/BLE
  stalls) therefore never pull the fit.
- sample arrivals (used only while the epoch has no ping): an arrival is always after the
  sample instant, so the estimator is the lower envelope of ``host - device``: per-bin
  minima (``arrival_bin_s``) and the line under all of them that is highest at their mean
  device time (the lower convex hull edge there, i.e. the linear-programming envelope). It is
  late by the link's minimum one-way latency, which one-way data cannot observe; subtract a
  known value with ``arrival_min_latency_s``.

Behaviour before sync: `to_host` raises `NotSyncedError` while the current epoch has no
observation at all. After the first observation it uses a pure offset with zero drift (the
best-RTT ping's midpoint, else the earliest-looking arrival: minimum ``host - device``);
`synced` becomes True once a line (drift) is fitted from ``min_fit_points`` points spanning
at least ``min_drift_span_s`` device seconds.

Counter wrap: device times are unwrapped into a monotonically increasing int (us, 64-bit
range, Python int). `unwrap`/`to_host` (no host time) take the candidate nearest the newest
value seen (within +-2**31 us, 35.8 min), so slightly out-of-order samples around a wrap land
on the right side of it. `add_ping`/`add_sample_arrival` also use the host clock: they take the
largest candidate not later than an upper bound predicted from the host time, which stays
right across link gaps of any length.

Reboot rule: an observation whose unwrapped device time lies more than
``reorder_tolerance_us`` before the newest device time seen, for every wrap count the host
clock allows, is a reboot (the counter restarted); so is an `add_uptime` value that does not
advance consistently with the host clock (went down, not explained by a u32 ms wrap). A
reboot starts a new epoch: history and fit are dropped, `reboots` and `epoch` increment, and
the rebooting observation becomes the new reference. `reset` starts a new epoch without
counting a reboot (e.g. another device). Samples of the old epoch still in flight after a
reboot would map onto the new epoch: callers tag each sample with `epoch` when decoded.

Out of scope: jumps of the host clock. Feed a monotonic host clock (``time.monotonic()``); a
stepped wall clock reads as a burst of delay or as drift. Not thread-safe: one owner.

Cost: `to_host` and `unwrap` are O(1); `add_sample_arrival` is O(1) except once per
``arrival_bin_s`` (O(window/bin) envelope refit); `add_ping` refits in O(pings in window)
(about 0.5 ms with 600 exchanges, i.e. 60 s at 10 Hz).

Device times are accepted as ints (numpy ints included) or integer-valued floats in
[0, 2**32); anything else, and NaN/inf host times, raise ValueError.
"""

from __future__ import annotations

import itertools
import math
from collections import deque
from dataclasses import dataclass, field
from numbers import Integral, Real

import numpy as np

__all__ = ["U32_SPAN_US", "NotSyncedError", "TimeSync", "TimeSyncParams"]

U32_SPAN_US = 1 << 32  # the device counter wraps after this many microseconds (71.6 min)
_HALF_SPAN_US = 1 << 31
_UPTIME_SPAN_MS = 1 << 32  # device_status.uptime_ms is u32 milliseconds (49.7 days)


class NotSyncedError(RuntimeError):
    """`TimeSync.to_host` was asked before the current epoch had any ping or arrival."""


# ---------------------------------------------------------------------------- parameters


@dataclass(frozen=True)
class TimeSyncParams:
    """Tuning of `TimeSync` (immutable).

    window_s: device seconds of history the fit uses (sliding window).
    ping_keep_fraction: fraction (0..1] of the window's pings, lowest RTT first, in the fit.
    ping_noise_s: seconds; weight floor of a ping, 1/(rtt - rtt_min + ping_noise_s)**2.
    min_fit_points: points (pings or arrival bins) needed before drift is fitted.
    min_drift_span_s: device seconds those points must span before drift is fitted.
    arrival_bin_s: device seconds per arrival bin (one minimum kept per bin).
    arrival_min_latency_s: seconds; known minimum one-way link latency subtracted from
        arrivals (0: arrival-only times are late by the link's minimum latency).
    max_drift_ppm: ppm; largest device/host rate error allowed for when predicting the
        device time from the host clock (wrap/reboot decisions), not a limit on the fit.
    jump_tolerance_s: seconds of slack on that prediction (must exceed the link's minimum
        one-way latency; stalls only make data later, which is always allowed).
    reorder_tolerance_us: microseconds a device time may lie behind the newest one seen and
        still count as out of order rather than as a reboot.
    max_pings: cap on stored exchanges per window (memory bound at very high ping rates).
    """

    window_s: float = 60.0
    ping_keep_fraction: float = 0.5
    ping_noise_s: float = 50e-6
    min_fit_points: int = 3
    min_drift_span_s: float = 5.0
    arrival_bin_s: float = 0.5
    arrival_min_latency_s: float = 0.0
    max_drift_ppm: float = 1000.0
    jump_tolerance_s: float = 2.0
    reorder_tolerance_us: int = 1_000_000
    max_pings: int = 4096

    def __post_init__(self) -> None:
        positive = ("window_s", "ping_noise_s", "arrival_bin_s", "jump_tolerance_s")
        for name in positive:
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0):
                raise ValueError(f"TimeSyncParams.{name} must be finite and > 0, got {value!r}")
        if not 0 < self.ping_keep_fraction <= 1:
            raise ValueError(
                f"TimeSyncParams.ping_keep_fraction must be in (0, 1], "
                f"got {self.ping_keep_fraction!r}"
            )
        if not (math.isfinite(self.min_drift_span_s) and self.min_drift_span_s >= 0):
            raise ValueError("TimeSyncParams.min_drift_span_s must be finite and >= 0")
        if not (math.isfinite(self.arrival_min_latency_s) and self.arrival_min_latency_s >= 0):
            raise ValueError("TimeSyncParams.arrival_min_latency_s must be finite and >= 0")
        if not (math.isfinite(self.max_drift_ppm) and 0 <= self.max_drift_ppm < 1e6):
            raise ValueError("TimeSyncParams.max_drift_ppm must be in [0, 1e6)")
        if self.min_fit_points < 2:
            raise ValueError("TimeSyncParams.min_fit_points must be >= 2")
        if not 0 <= self.reorder_tolerance_us < _HALF_SPAN_US:
            raise ValueError("TimeSyncParams.reorder_tolerance_us must be in [0, 2**31)")
        if self.max_pings < 1:
            raise ValueError("TimeSyncParams.max_pings must be >= 1")


# ---------------------------------------------------------------------------- state


@dataclass
class _Epoch:
    """Mutable state of one device power cycle. x, y: see the module docstring (seconds)."""

    last_u: int | None = None  # newest unwrapped device time seen, us
    has_ref: bool = False  # d0/h0 set (by the first observation carrying a host time)
    d0: int = 0  # unwrapped device time of the reference observation, us
    h0: float = 0.0  # host time of the reference observation, s
    cmin_y: float = math.inf  # min over observations of (host upper bound - h0 - x), s
    cmin_host: float = 0.0  # host time at which cmin_y was observed, s
    pings: deque = field(default_factory=deque)  # (x_s, y_s, rtt_s), oldest first
    bins: deque = field(default_factory=deque)  # closed arrival bins: (x_s, y_min_s)
    open_bin: int | None = None  # index floor(x / arrival_bin_s) of the bin being filled
    open_x: float = 0.0  # x of the open bin's minimum, s
    open_y: float = math.inf  # the open bin's minimum y, s
    last_uptime_ms: int | None = None  # newest device_status.uptime_ms, ms
    last_uptime_host: float = 0.0  # host time it arrived, s


# ---------------------------------------------------------------------------- derived


@dataclass(frozen=True)
class _Fit:
    """A fitted mapping y = c + m (x - xr) (seconds), plus its quality figures."""

    source: str  # "ping" or "arrival"
    xr: float  # s
    c: float  # s
    m: float  # host s per device s, minus 1
    line: bool  # m fitted from data (else assumed 0)
    rtt_s: float  # best round trip in the window, s (NaN for arrivals)
    uncertainty_s: float  # s


def _weighted_line(x: np.ndarray, y: np.ndarray, w: np.ndarray) -> tuple[float, float, float]:
    """Weighted least squares y = c + m (x - xr); returns (xr, c, m)."""
    sw = w.sum()
    xr = float((w * x).sum() / sw)
    c = float((w * y).sum() / sw)
    dx = x - xr
    sxx = float((w * dx * dx).sum())
    m = float((w * dx * (y - c)).sum() / sxx) if sxx > 0 else 0.0
    return xr, c, m


def _fit_pings(pings: deque, params: TimeSyncParams) -> _Fit:
    """Robust line through the lowest-RTT exchanges (x, y, rtt in seconds)."""
    arr = np.asarray(pings, dtype=float)
    x, y, rtt = arr[:, 0], arr[:, 1], arr[:, 2]
    rtt_min = float(rtt.min())
    if len(rtt) > 1 and params.ping_keep_fraction < 1:
        keep = rtt <= np.quantile(rtt, params.ping_keep_fraction)
        x, y, rtt = x[keep], y[keep], rtt[keep]
    w = 1.0 / (rtt - rtt_min + params.ping_noise_s) ** 2
    span = float(x.max() - x.min())
    line = len(x) >= params.min_fit_points and span >= params.min_drift_span_s
    if line:
        xr, c, m = _weighted_line(x, y, w)
        resid = y - (c + m * (x - xr))
        mad = float(np.median(np.abs(resid - np.median(resid))))
        good = np.abs(resid) <= max(4.0 * 1.4826 * mad, 2.0 * params.ping_noise_s)
        if not good.all() and good.sum() >= params.min_fit_points:
            x, y, w = x[good], y[good], w[good]
            if float(x.max() - x.min()) >= params.min_drift_span_s:
                xr, c, m = _weighted_line(x, y, w)
            else:
                xr, c, m = _weighted_line(x, y, w)[0], float(np.average(y, weights=w)), 0.0
                line = False
    else:
        xr, c, m = float(np.average(x, weights=w)), float(np.average(y, weights=w)), 0.0
    resid = y - (c + m * (x - xr))
    rms = float(np.sqrt(np.average(resid * resid, weights=w)))
    return _Fit("ping", xr, c, m, line, rtt_min, rtt_min / 2 + rms)


def _lower_hull(pts: list[tuple[float, float]]) -> list[tuple[float, float]]:
    """Lower convex hull of points sorted by x (monotone chain)."""
    hull: list[tuple[float, float]] = []
    for p in pts:
        while len(hull) >= 2:
            (x1, y1), (x2, y2) = hull[-2], hull[-1]
            if (x2 - x1) * (p[1] - y1) - (y2 - y1) * (p[0] - x1) <= 0:
                hull.pop()
            else:
                break
        hull.append(p)
    return hull


def _fit_envelope(bins: deque, params: TimeSyncParams) -> _Fit:
    """The line under all bin minima that is highest at their mean x (seconds)."""
    pts = sorted(bins)
    xs = [p[0] for p in pts]
    span = xs[-1] - xs[0]
    if len(pts) < params.min_fit_points or span < params.min_drift_span_s:
        x0, y0 = min(pts, key=lambda p: p[1])
        return _Fit("arrival", x0, y0, 0.0, False, math.nan, 0.0)
    xm = sum(xs) / len(xs)
    hull = _lower_hull(pts)
    m = 0.0
    c = min(p[1] for p in pts)
    for (x1, y1), (x2, y2) in itertools.pairwise(hull):
        if x1 <= xm <= x2 and x2 > x1:
            m = (y2 - y1) / (x2 - x1)
            c = y1 + m * (xm - x1)
            break
    scatter = sum(p[1] - (c + m * (p[0] - xm)) for p in pts) / len(pts)
    return _Fit("arrival", xm, c, m, True, math.nan, scatter)


# ---------------------------------------------------------------------------- validation


def _check_u32(value: object, name: str = "device_time_us") -> int:
    if isinstance(value, bool) or not isinstance(value, Integral):
        if isinstance(value, Real) and math.isfinite(value) and float(value).is_integer():
            value = int(value)
        else:
            raise ValueError(f"{name} must be an integer u32 (microseconds), got {value!r}")
    value = int(value)
    if not 0 <= value < U32_SPAN_US:
        raise ValueError(f"{name} must be in [0, 2**32), got {value}")
    return value


def _check_time(value: object, name: str) -> float:
    if isinstance(value, bool) or not isinstance(value, Real):
        raise ValueError(f"{name} must be a finite number of seconds, got {value!r}")
    value = float(value)
    if not math.isfinite(value):
        raise ValueError(f"{name} must be a finite number of seconds, got {value!r}")
    return value


# ---------------------------------------------------------------------------- TimeSync


class TimeSync:
    """Maps the device's u32 microsecond clock to host seconds (offset + drift fit).

    See the module docstring for the model, the fallback before sync and the reboot rule.
    Host times are seconds on one monotonic host clock (e.g. ``time.monotonic()``); device
    times are raw u32 microseconds as on the wire unless a name says ``unwrapped``.
    """

    def __init__(self, params: TimeSyncParams | None = None) -> None:
        self.params = params if params is not None else TimeSyncParams()
        self._ep = _Epoch()
        self._fit: _Fit | None = None
        self._epoch = 0
        self._reboots = 0

    # -- inputs ----------------------------------------------------------------------

    def add_ping(self, host_send_s: float, host_recv_s: float, device_time_us: int) -> None:
        """Add one ping/pong exchange.

        host_send_s: host clock (s) just before `ping` was sent.
        host_recv_s: host clock (s) when its `pong` was received (>= host_send_s).
        device_time_us: the pong's ``device_time_us`` (raw u32 us).
        Raises ValueError on NaN/inf times, recv before send, or a non-u32 device time.
        """
        send = _check_time(host_send_s, "host_send_s")
        recv = _check_time(host_recv_s, "host_recv_s")
        if recv < send:
            raise ValueError(
                f"host_recv_s ({recv!r}) is before host_send_s ({send!r}): "
                "a pong cannot arrive before its ping was sent"
            )
        raw = _check_u32(device_time_us)
        u = self._observe(raw, recv)
        ep, p = self._ep, self.params
        x = (u - ep.d0) * 1e-6
        ep.pings.append((x, 0.5 * (send + recv) - ep.h0 - x, recv - send))
        while len(ep.pings) > p.max_pings or x - ep.pings[0][0] > p.window_s:
            ep.pings.popleft()
        self._fit = _fit_pings(ep.pings, p)

    def add_sample_arrival(self, host_recv_s: float, device_time_us: int) -> None:
        """Add one sample's arrival: host clock (s) when read, and its raw u32 timestamp (us).

        One-way: the arrival is after the sample instant, so only the lower envelope of
        ``host - device`` is used. Drives the fit only while the epoch has no ping.
        Raises ValueError on a NaN/inf host time or a non-u32 device time.
        """
        recv = _check_time(host_recv_s, "host_recv_s")
        raw = _check_u32(device_time_us)
        u = self._observe(raw, recv)
        ep, p = self._ep, self.params
        x = (u - ep.d0) * 1e-6
        y = recv - ep.h0 - x - p.arrival_min_latency_s
        index = math.floor(x / p.arrival_bin_s)
        if ep.open_bin is None:
            ep.open_bin = index
        elif index > ep.open_bin:  # close the open bin; older samples fold into the open one
            ep.bins.append((ep.open_x, ep.open_y))
            while ep.bins and x - ep.bins[0][0] > p.window_s:
                ep.bins.popleft()
            ep.open_bin, ep.open_y = index, math.inf
            if not ep.pings:
                self._fit = _fit_envelope(ep.bins, p)
        if y < ep.open_y:
            ep.open_x, ep.open_y = x, y
            if not ep.pings and not ep.bins:  # fallback: earliest-looking arrival, no drift
                self._fit = _Fit("arrival", x, y, 0.0, False, math.nan, 0.0)

    def add_uptime(self, host_recv_s: float, uptime_ms: int) -> bool:
        """Add a ``device_status.uptime_ms`` (u32 ms) received at host_recv_s (s).

        An uptime that did not advance by about the elapsed host time (modulo the u32 ms
        wrap, within ``jump_tolerance_s`` and ``max_drift_ppm``), e.g. one that went down, is
        a reboot: a new epoch starts (the next ping or arrival becomes its reference).
        Returns True when this call detected a reboot. Raises ValueError on bad input.
        """
        recv = _check_time(host_recv_s, "host_recv_s")
        up = _check_u32(uptime_ms, "uptime_ms")
        ep = self._ep
        rebooted = False
        if ep.last_uptime_ms is not None:
            forward_ms = (up - ep.last_uptime_ms) % _UPTIME_SPAN_MS
            elapsed_ms = max(recv - ep.last_uptime_host, 0.0) * 1e3
            allowed_ms = elapsed_ms * (1 + self.params.max_drift_ppm * 1e-6)
            if forward_ms > allowed_ms + self.params.jump_tolerance_s * 1e3:
                self._new_epoch(reboot=True)
                rebooted = True
        self._ep.last_uptime_ms, self._ep.last_uptime_host = up, recv
        return rebooted

    def reset(self) -> None:
        """Forget all sync data and start a new epoch (not counted as a reboot)."""
        self._new_epoch(reboot=False)

    # -- outputs ---------------------------------------------------------------------

    def unwrap(self, device_time_us: int) -> int:
        """Unwrapped device time (int us, monotonic) for a raw u32 device time (us).

        Takes the candidate ``device_time_us + k * 2**32`` nearest the newest device time seen
        in this epoch (the raw value itself when none) and advances that newest value, so any
        sequence with forward steps below 2**31 us unwraps monotonically. Never starts a new
        epoch (that needs a host time: `add_ping`, `add_sample_arrival`, `add_uptime`).
        """
        raw = _check_u32(device_time_us)
        last = self._ep.last_u
        if last is None:
            self._ep.last_u = raw
            return raw
        u = raw + ((last - raw + _HALF_SPAN_US) // U32_SPAN_US) * U32_SPAN_US
        if u > last:
            self._ep.last_u = u
        return u

    def to_host(self, device_time_us: int) -> float:
        """Host time (s) of a raw u32 device time (us), unwrapped as by `unwrap`. O(1).

        Raises NotSyncedError while the current epoch has no ping or arrival yet; before
        drift is fitted (`synced` False) it applies the first estimate's offset, no drift.
        """
        u = self.unwrap(device_time_us)
        fit = self._fit
        if fit is None:
            raise NotSyncedError(
                "no ping/pong or sample arrival in this epoch yet: call add_ping() or "
                "add_sample_arrival() before to_host()"
            )
        ep = self._ep
        x = (u - ep.d0) * 1e-6
        return ep.h0 + x + fit.c + fit.m * (x - fit.xr)

    def to_device(self, host_s: float) -> int:
        """Unwrapped device time (int us) at host time host_s (s); inverse of `to_host`.

        Raises NotSyncedError before any sync data, ValueError on NaN/inf.
        """
        host = _check_time(host_s, "host_s")
        fit = self._fit
        if fit is None:
            raise NotSyncedError("no ping/pong or sample arrival in this epoch yet")
        ep = self._ep
        x = (host - ep.h0 - fit.c + fit.m * fit.xr) / (1 + fit.m)
        return ep.d0 + round(x * 1e6)

    @property
    def offset_s(self) -> float:
        """host_s - unwrapped_device_us * 1e-6 (s) at the newest device time seen; NaN unsynced."""
        ep, fit = self._ep, self._fit
        if fit is None or ep.last_u is None:
            return math.nan
        x = (ep.last_u - ep.d0) * 1e-6
        return ep.h0 + x + fit.c + fit.m * (x - fit.xr) - ep.last_u * 1e-6

    @property
    def drift_ppm(self) -> float:
        """Device clock rate error vs the host (ppm, + = device runs fast); 0 until fitted.

        NaN before any sync data in this epoch.
        """
        if self._fit is None:
            return math.nan
        return (1.0 / (1.0 + self._fit.m) - 1.0) * 1e6

    @property
    def rtt_s(self) -> float:
        """Smallest ping round trip (s) in the current window; NaN without pings."""
        return self._fit.rtt_s if self._fit is not None else math.nan

    @property
    def uncertainty_s(self) -> float:
        """Rough error of `to_host` (s) near the window; NaN before any sync data.

        Pings: half the best RTT (the most path asymmetry can bias a midpoint) plus the fit's
        weighted RMS residual. Arrivals: mean height of the bin minima above the envelope;
        it excludes the unobservable minimum link latency (see ``arrival_min_latency_s``).
        """
        return self._fit.uncertainty_s if self._fit is not None else math.nan

    @property
    def synced(self) -> bool:
        """True once drift is fitted in this epoch (``min_fit_points``, ``min_drift_span_s``)."""
        return self._fit is not None and self._fit.line

    @property
    def source(self) -> str:
        """What drives the mapping now: ``"ping"``, ``"arrival"`` or ``"none"``."""
        return self._fit.source if self._fit is not None else "none"

    @property
    def reboots(self) -> int:
        """Device reboots detected since construction."""
        return self._reboots

    @property
    def epoch(self) -> int:
        """Epoch number: 0 at start, +1 on every reboot or `reset`."""
        return self._epoch

    # -- internals -------------------------------------------------------------------

    def _new_epoch(self, *, reboot: bool) -> None:
        self._ep = _Epoch()
        self._fit = None
        self._epoch += 1
        if reboot:
            self._reboots += 1

    def _observe(self, raw: int, host_s: float) -> int:
        """Unwrap raw (u32 us) observed no later than host_s (s); detect reboots."""
        ep, p = self._ep, self.params
        u = raw
        if ep.last_u is not None:
            if ep.has_ref:
                # upper bound of the device time now: lower envelope offset + slack
                slack = p.jump_tolerance_s + p.max_drift_ppm * 1e-6 * abs(host_s - ep.cmin_host)
                bound = ep.d0 + math.floor((host_s - ep.h0 - ep.cmin_y + slack) * 1e6)
                u = raw + ((bound - raw) // U32_SPAN_US) * U32_SPAN_US
            else:
                u = raw + ((ep.last_u - raw + _HALF_SPAN_US) // U32_SPAN_US) * U32_SPAN_US
            if u < ep.last_u - p.reorder_tolerance_us:
                self._new_epoch(reboot=True)
                ep, u = self._ep, raw
        if not ep.has_ref:
            ep.has_ref, ep.d0, ep.h0 = True, u, host_s
        if ep.last_u is None or u > ep.last_u:
            ep.last_u = u
        y_upper = host_s - ep.h0 - (u - ep.d0) * 1e-6
        if y_upper < ep.cmin_y:
            ep.cmin_y, ep.cmin_host = y_upper, host_s
        return u
