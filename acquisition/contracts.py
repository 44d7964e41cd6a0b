"""Data contracts shared by every stage: stream description, block, run metadata.

A *source* describes its stream once (:class:`StreamDescription`) and then yields
:class:`Block` objects in order. Live and replayed streams yield the same blocks, so every
consumer is tested once for both. Sample times are integers in nanoseconds derived from the
sample index and the sample rate, never accumulated floats.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from fractions import Fraction
from typing import Literal

import numpy as np
from numpy.typing import NDArray

from acquisition.errors import ConfigurationError
from models.geometry import GearPair, OperatingPoint

STANDARD_GRAVITY = 9.80665  # m/s^2 per g (ISO 80000-3)

Direction = Literal["x", "y", "z"]


def _require(cond: bool, name: str, value: object, allowed: str) -> None:
    if not cond:
        raise ConfigurationError(f"{name} must be {allowed}, got {value!r}")


@dataclass(frozen=True, slots=True)
class ChannelInfo:
    """One accelerometer channel.

    Parameters
    ----------
    name : str
        Short identifier, used in entity paths and tables (``pinion_x``).
    location : str
        Where the sensor sits (``pinion bearing housing``).
    direction : {"x", "y", "z"}
        Measuring axis: x is tangential (off the line of action), y radial (along the line of
        action), as in the seed study.
    unit : str
        Unit of the samples this channel delivers (``m/s^2``).
    sensitivity_mv_per_g : float
        Sensor sensitivity (mV/g), > 0.
    range_v : float
        Input range of the card (+-V), > 0.
    """

    name: str
    location: str = ""
    direction: Direction = "x"
    unit: str = "m/s^2"
    sensitivity_mv_per_g: float = 100.0
    range_v: float = 5.0

    def __post_init__(self) -> None:
        _require(
            bool(self.name) and self.name.replace("_", "").isalnum(),
            "channel name",
            self.name,
            "a non-empty identifier of letters, digits and '_'",
        )
        _require(self.direction in ("x", "y", "z"), "direction", self.direction, "x, y or z")
        _require(
            math.isfinite(self.sensitivity_mv_per_g) and self.sensitivity_mv_per_g > 0,
            f"sensitivity_mv_per_g of channel {self.name}",
            self.sensitivity_mv_per_g,
            "> 0",
        )
        _require(self.range_v > 0, f"range_v of channel {self.name}", self.range_v, "> 0")

    @property
    def volts_per_m_s2(self) -> float:
        """Sensitivity in V per m/s^2."""
        return self.sensitivity_mv_per_g * 1e-3 / STANDARD_GRAVITY

    @property
    def full_scale_m_s2(self) -> float:
        """Largest measurable acceleration before the card clips (m/s^2)."""
        return self.range_v / self.volts_per_m_s2


@dataclass(frozen=True, slots=True)
class DeviceInfo:
    """The acquisition device (card) that produced the stream."""

    model: str = "NI-9234 (synthetic)"
    serial: str = "SIM-0001"
    adc_bits: int = 24
    coupling: Literal["AC", "DC"] = "AC"
    ac_cutoff_hz: float = 0.5
    antialias_fraction: float = 0.45
    timebase: str = "external"

    def __post_init__(self) -> None:
        _require(1 <= self.adc_bits <= 32, "adc_bits", self.adc_bits, "in 1..32")
        _require(self.coupling in ("AC", "DC"), "coupling", self.coupling, "AC or DC")


@dataclass(frozen=True, slots=True)
class StreamDescription:
    """What a source delivers: rate, channels, device and the absolute start time.

    ``fs_hz`` is the actual sample rate; ``requested_fs_hz`` what the user asked for (they
    differ when a real card coerces the rate to one it can produce).
    """

    fs_hz: float
    channels: tuple[ChannelInfo, ...]
    device: DeviceInfo = field(default_factory=DeviceInfo)
    start_time_ns: int = 0
    requested_fs_hz: float | None = None

    def __post_init__(self) -> None:
        _require(math.isfinite(self.fs_hz) and self.fs_hz > 0, "fs_hz", self.fs_hz, "> 0")
        _require(
            1 <= len(self.channels) <= 4,
            "number of channels",
            len(self.channels),
            "1..4 (the NI-9234 has 4)",
        )
        names = [c.name for c in self.channels]
        _require(len(set(names)) == len(names), "channel names", names, "unique")
        _require(
            isinstance(self.start_time_ns, int) and self.start_time_ns >= 0,
            "start_time_ns",
            self.start_time_ns,
            "a non-negative integer",
        )

    @property
    def n_channels(self) -> int:
        return len(self.channels)

    @property
    def channel_names(self) -> tuple[str, ...]:
        return tuple(c.name for c in self.channels)

    def sample_time_ns(self, index: int) -> int:
        """Absolute time (ns since epoch) of sample ``index``, exact to the nearest ns.

        Computed in rational arithmetic: start + round(index * 1e9 / fs).
        """
        rate = Fraction(self.fs_hz).limit_denominator(10**9)
        num = index * 10**9 * rate.denominator
        return self.start_time_ns + (2 * num + rate.numerator) // (2 * rate.numerator)

    def sample_index_at(self, time_ns: int) -> int:
        """First sample index whose time is >= ``time_ns``."""
        rate = Fraction(self.fs_hz).limit_denominator(10**9)
        rel = time_ns - self.start_time_ns
        idx = -((-rel * rate.numerator) // (10**9 * rate.denominator))  # ceil
        while idx > 0 and self.sample_time_ns(idx - 1) >= time_ns:
            idx -= 1
        while self.sample_time_ns(idx) < time_ns:
            idx += 1
        return max(idx, 0)


@dataclass(frozen=True, slots=True, eq=False)
class Block:
    """A block of simultaneous samples.

    Parameters
    ----------
    data : ndarray of float32, shape (n_channels, n_samples)
        Samples in SI units (m/s^2), read-only. float32 holds the 24-bit card resolution.
    first_sample : int
        Index of the block's first sample since stream start.
    start_time_ns : int
        Absolute time of the first sample (ns since epoch), from ``first_sample``.
    sequence : int
        Block counter, 0, 1, 2, ... A jump means blocks were lost.
    """

    data: NDArray[np.float32]
    first_sample: int
    start_time_ns: int
    sequence: int

    def __post_init__(self) -> None:
        d = self.data
        if not isinstance(d, np.ndarray) or d.ndim != 2:
            shape = getattr(d, "shape", None)
            raise ConfigurationError(
                f"block data must be a 2D array of shape (n_channels, n_samples), got shape {shape}"
            )
        if d.dtype != np.float32:
            raise ConfigurationError(f"block data must be float32, got {d.dtype}")
        if d.flags.writeable:
            d = d.copy()
            d.flags.writeable = False
            object.__setattr__(self, "data", d)
        _require(self.first_sample >= 0, "first_sample", self.first_sample, ">= 0")

    @property
    def n_samples(self) -> int:
        return int(self.data.shape[1])

    @property
    def n_channels(self) -> int:
        return int(self.data.shape[0])

    @property
    def end_sample(self) -> int:
        """Index one past the last sample."""
        return self.first_sample + self.n_samples

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, Block):
            return NotImplemented
        return (
            self.first_sample == other.first_sample
            and self.start_time_ns == other.start_time_ns
            and self.sequence == other.sequence
            and self.data.shape == other.data.shape
            and bool(np.array_equal(self.data.view(np.uint32), other.data.view(np.uint32)))
        )

    __hash__ = None  # type: ignore[assignment]


def make_block(
    stream: StreamDescription, data: NDArray[np.floating], first_sample: int, sequence: int
) -> Block:
    """Build a block whose start time follows from ``first_sample`` and the stream rate."""
    if data.shape[0] != stream.n_channels:
        raise ConfigurationError(
            f"block has {data.shape[0]} channels, the stream describes {stream.n_channels}"
        )
    return Block(
        data=np.ascontiguousarray(data, dtype=np.float32),
        first_sample=first_sample,
        start_time_ns=stream.sample_time_ns(first_sample),
        sequence=sequence,
    )


@dataclass(frozen=True, slots=True)
class RunMetadata:
    """What was run: the conditions a recording was made under, for re-analysis years later.

    ``operating_point_known`` is False when the speed was not given (an import without
    ``--rpm`` from a file that does not say it): ``operating_point`` then holds the bench
    defaults as placeholders, not a measurement, and analysis must not trust its speed.
    Recordings written before the field existed read as True (the dataclass default).
    """

    operating_point: OperatingPoint = field(default_factory=OperatingPoint)
    gear_pair: GearPair = field(default_factory=GearPair)
    fault: str = "healthy"
    seed: int | None = None
    software_version: str = ""
    run_id: str = ""
    operator_note: str = ""
    source: str = "synthetic"
    operating_point_known: bool = True
