"""IMU error model and datasheet presets.

Per module and axis, in the sensor frame S (SI units at the interface)::

    accel_meas = Q(sat(M_a @ accel_true + b_a(t) + n_a))      m/s^2
    gyro_meas  = Q(sat(M_g @ gyro_true  + b_g(t) + n_g))      rad/s

* ``M = I + diag(scale error) + cross-axis``: scale errors ~ N(0, scale_sd), off-diagonal
  cross-axis terms ~ N(0, cross_axis_sd) (fractions), drawn once per module.
* ``b(t)``: turn-on bias ~ N(0, bias_sd) plus a random walk of ``bias_rw`` per sqrt(s).
* ``n``: white noise, per-sample sd = noise_density * sqrt(rate / 2) (noise bandwidth =
  Nyquist).
* ``sat``: clip at the full-scale range, ``accel_range_g * 9.80665`` m/s^2 and
  ``gyro_range_dps`` deg/s; ``Q``: round to int16 counts, full scale = 32768 counts.

Datasheet "typ" values are treated as 1 sigma (Bosch states this for its typ values).
Bias random walk is not a datasheet figure; the values are typical of consumer MEMS.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

G0 = 9.80665  # m/s^2 per g (counts scale)
DEG = np.pi / 180.0


@dataclass(frozen=True)
class ImuSpec:
    """An IMU's error figures, in datasheet units (converted by the properties).

    accel_noise_ug: accel white-noise density, µg/√Hz. gyro_noise_mdps: gyro white-noise
    density, mdps/√Hz. accel_bias_mg: accel zero-g offset sd, mg. gyro_bias_dps: gyro
    zero-rate offset sd, °/s. accel_bias_rw: accel bias random walk, m/s^2/√s.
    gyro_bias_rw: gyro bias random walk, rad/s/√s. *_scale_sd, *_cross_axis_sd:
    fractions (0.01 = 1 %). accel_range_g: ±g full scale. gyro_range_dps: ±°/s full scale.
    quantize: round to int16 counts (otherwise floats pass unrounded; counts still given).
    """

    name: str
    accel_noise_ug: float
    gyro_noise_mdps: float
    accel_bias_mg: float
    gyro_bias_dps: float
    accel_bias_rw: float
    gyro_bias_rw: float
    accel_scale_sd: float
    gyro_scale_sd: float
    accel_cross_axis_sd: float
    gyro_cross_axis_sd: float
    accel_range_g: float = 16.0
    gyro_range_dps: float = 2000.0
    quantize: bool = True

    @property
    def accel_full_scale(self) -> float:
        """m/s^2 at ±32768 counts."""
        return self.accel_range_g * G0

    @property
    def gyro_full_scale(self) -> float:
        """rad/s at ±32768 counts."""
        return self.gyro_range_dps * DEG

    @property
    def accel_lsb(self) -> float:
        """m/s^2 per count."""
        return self.accel_full_scale / 32768.0

    @property
    def gyro_lsb(self) -> float:
        """rad/s per count."""
        return self.gyro_full_scale / 32768.0

    def noise_sd(self, rate_hz: float) -> tuple[float, float]:
        """Per-sample white-noise sd (accel m/s^2, gyro rad/s) at ``rate_hz``."""
        bw = np.sqrt(rate_hz / 2.0)
        return self.accel_noise_ug * 1e-6 * G0 * bw, self.gyro_noise_mdps * 1e-3 * DEG * bw

    def with_ranges(
        self, accel_range_g: float | None = None, gyro_range_dps: float | None = None
    ) -> ImuSpec:
        """The same sensor at other full-scale settings."""
        return replace(
            self,
            accel_range_g=accel_range_g or self.accel_range_g,
            gyro_range_dps=gyro_range_dps or self.gyro_range_dps,
        )


IMU_PRESETS: dict[str, ImuSpec] = {
    # Bosch BMI270 (BST-BMI270-DS000): accel noise density 160 µg/√Hz; gyro noise density
    # 7 mdps/√Hz (performance mode, "< 7"); accel zero-g offset ±20 mg; gyro zero-rate
    # offset ±0.5 °/s; sensitivity tolerance ±0.4 % (gyro), ±0.4 % taken for accel; cross
    # axis ±0.5 % (accel), ±2 % treated as max / 3 for gyro.
    "bmi270": ImuSpec("bmi270", accel_noise_ug=160.0, gyro_noise_mdps=7.0,
                      accel_bias_mg=20.0, gyro_bias_dps=0.5, accel_bias_rw=1e-4,
                      gyro_bias_rw=2e-5, accel_scale_sd=0.004, gyro_scale_sd=0.004,
                      accel_cross_axis_sd=0.005, gyro_cross_axis_sd=0.007),
    # TDK InvenSense ICM-42688-P (DS-000347): accel noise 70 µg/√Hz; gyro noise
    # 2.8 mdps/√Hz; accel zero-g offset ±20 mg; gyro zero-rate offset ±0.5 °/s; sensitivity
    # tolerance ±0.5 % (both); cross axis ±1 % (accel), ±1.25 % (gyro).
    "icm42688p": ImuSpec("icm42688p", accel_noise_ug=70.0, gyro_noise_mdps=2.8,
                         accel_bias_mg=20.0, gyro_bias_dps=0.5, accel_bias_rw=6e-5,
                         gyro_bias_rw=1e-5, accel_scale_sd=0.005, gyro_scale_sd=0.005,
                         accel_cross_axis_sd=0.01, gyro_cross_axis_sd=0.0125),
    # ST LSM6DSO (DS12140): accel noise density 70 µg/√Hz (high-performance mode); gyro
    # rate noise density 3.8 mdps/√Hz; accel zero-g offset ±20 mg; gyro zero-rate level
    # ±1 °/s; sensitivity tolerance ±1 % (both); cross axis ±1 % (typical, not in table).
    "lsm6dso": ImuSpec("lsm6dso", accel_noise_ug=70.0, gyro_noise_mdps=3.8,
                       accel_bias_mg=20.0, gyro_bias_dps=1.0, accel_bias_rw=6e-5,
                       gyro_bias_rw=1.5e-5, accel_scale_sd=0.01, gyro_scale_sd=0.01,
                       accel_cross_axis_sd=0.01, gyro_cross_axis_sd=0.01),
    # No errors at all: the true specific force and angular rate, unquantised.
    "ideal": ImuSpec("ideal", 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0,
                     quantize=False),
}  # fmt: skip
_ALIASES = {"icm-42688-p": "icm42688p", "icm42688": "icm42688p", "bmi-270": "bmi270"}


def imu_spec(imu: str | ImuSpec) -> ImuSpec:
    """An :class:`ImuSpec` from a preset name (bmi270, icm42688p, lsm6dso, ideal) or itself."""
    if isinstance(imu, ImuSpec):
        return imu
    key = _ALIASES.get(str(imu).lower(), str(imu).lower())
    if key not in IMU_PRESETS:
        raise ValueError(f"imu: unknown preset {imu!r} (known: {', '.join(IMU_PRESETS)})")
    return IMU_PRESETS[key]


class ImuErrorModel:
    """Stateful error model for ``n`` modules (bias random walk carries across calls).

    Drawn once from ``rng``: ``accel_matrix``/``gyro_matrix`` (n, 3, 3) and turn-on biases
    ``accel_bias0`` (n, 3) m/s^2, ``gyro_bias0`` (n, 3) rad/s.
    """

    def __init__(self, spec: ImuSpec, rate_hz: float, rng: np.random.Generator, n: int = 6) -> None:
        self.spec, self.rate_hz, self.n = spec, float(rate_hz), n

        def matrix(scale_sd: float, cross_sd: float) -> np.ndarray:
            m = np.eye(3) + rng.normal(0.0, cross_sd, (n, 3, 3)) * (1 - np.eye(3))
            return m + np.eye(3) * rng.normal(0.0, scale_sd, (n, 1, 3))

        self.accel_matrix = matrix(spec.accel_scale_sd, spec.accel_cross_axis_sd)
        self.gyro_matrix = matrix(spec.gyro_scale_sd, spec.gyro_cross_axis_sd)
        self.accel_bias0 = rng.normal(0.0, spec.accel_bias_mg * 1e-3 * G0, (n, 3))
        self.gyro_bias0 = rng.normal(0.0, spec.gyro_bias_dps * DEG, (n, 3))
        self._ba = self.accel_bias0.copy()
        self._bg = self.gyro_bias0.copy()

    def _walk(self, b0: np.ndarray, rw: float, m: int, rng: np.random.Generator) -> np.ndarray:
        if rw == 0.0:
            return np.broadcast_to(b0, (m, *b0.shape)).copy()
        steps = rng.normal(0.0, rw * np.sqrt(1.0 / self.rate_hz), (m, *b0.shape))
        steps[0] = 0.0
        return b0 + np.cumsum(steps, axis=0)

    def apply(
        self, accel_true: np.ndarray, gyro_true: np.ndarray, rng: np.random.Generator
    ) -> dict[str, np.ndarray]:
        """Measured values for true accel (m, n, 3) m/s^2 and gyro (m, n, 3) rad/s.

        Returns ``accel``, ``gyro`` (m, n, 3) SI after the model; ``accel_counts``,
        ``gyro_counts`` (m, n, 3) int16; ``saturated`` (m, n) bool (any axis of either
        sensor at full scale); ``accel_bias``, ``gyro_bias`` (m, n, 3) the true biases.
        """
        s = self.spec
        m = accel_true.shape[0]
        ba = self._walk(self._ba, s.accel_bias_rw, m, rng)
        bg = self._walk(self._bg, s.gyro_bias_rw, m, rng)
        if m:
            self._ba = ba[-1] + (
                rng.normal(0.0, s.accel_bias_rw / np.sqrt(self.rate_hz), self._ba.shape)
                if s.accel_bias_rw
                else 0.0
            )
            self._bg = bg[-1] + (
                rng.normal(0.0, s.gyro_bias_rw / np.sqrt(self.rate_hz), self._bg.shape)
                if s.gyro_bias_rw
                else 0.0
            )
        sa, sg = s.noise_sd(self.rate_hz)
        a = np.einsum("nij,mnj->mni", self.accel_matrix, accel_true) + ba
        g = np.einsum("nij,mnj->mni", self.gyro_matrix, gyro_true) + bg
        if sa:
            a = a + rng.normal(0.0, sa, a.shape)
        if sg:
            g = g + rng.normal(0.0, sg, g.shape)
        a_out, a_cnt, a_sat = _quantize(a, s.accel_lsb, s.quantize)
        g_out, g_cnt, g_sat = _quantize(g, s.gyro_lsb, s.quantize)
        return {
            "accel": a_out,
            "gyro": g_out,
            "accel_counts": a_cnt,
            "gyro_counts": g_cnt,
            "saturated": np.any(a_sat | g_sat, axis=-1),
            "accel_bias": ba,
            "gyro_bias": bg,
        }


def _quantize(x: np.ndarray, lsb: float, quantize: bool):
    """(values SI, int16 counts, saturated per axis) for x in SI with ``lsb`` SI/count."""
    raw = x / lsb
    sat = (raw >= 32767.0) | (raw <= -32768.0)
    counts = np.clip(np.rint(raw), -32768, 32767).astype(np.int16)
    if quantize:
        return counts.astype(float) * lsb, counts, sat
    return np.clip(x, -32768 * lsb, 32767 * lsb), counts, sat
