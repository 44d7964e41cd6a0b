"""The push-style analyser: blocks in (:meth:`Analyzer.feed`), one result out (:meth:`finish`).

Bounded memory: one spectral batch, the integration filter states, moment sums, tacho edge
times, and at most ``settings.tsa_s`` seconds buffered from the start of the record for the
time-synchronous average. Integration (a compiled kernel, :mod:`processing.integration_kernel`)
runs on the analysing thread, or with ``GEARBENCH_INTEGRATION_THREADS=2`` on two helper
threads shared by the process, beside the spectra (numpy, scipy and the kernel release the
GIL). Blocks are gathered to :attr:`Analyzer.CHUNK` samples per step.

Gaps (a block whose ``first_sample`` is past the end of the previous one) are respected: the
spectral segments, the integration filters and the tacho edges restart after a gap, the TSA
uses the span before the first gap, and a ``recording_gaps`` notice says so.
"""

from __future__ import annotations

import functools
import math
import os
import threading
from concurrent.futures import ThreadPoolExecutor
from types import TracebackType

import numpy as np
from numpy.typing import NDArray

from gearbench_core.errors import require
from gearbench_core.notices import Notice
from gearbench_core.stream import Block, StreamDescription
from processing.analysis.result import AnalysisResult
from processing.analysis.settings import AnalysisSettings
from processing.analysis.summary import summarize
from processing.errors import ProcessingError
from processing.integration import TimeIntegrator
from processing.metrics import MomentAccumulator
from processing.spectra import SpectrumAccumulator
from processing.speed_profile import MeshBaseband, SegmentedBasebandProfile, TachoEdges

# No accelerometer measures 1e7 m/s^2 (about 1 million g; shock sensors stop near 1e5 g).
ABSURD_M_S2 = 1e7
# A card cannot deliver samples far beyond its input range: beyond this factor they are corrupt.
OVER_RANGE_FACTOR = 1.5


# the one parameter check of the project, raising this package's error
_req = functools.partial(require, error=ProcessingError)


_POOL: tuple[int, ThreadPoolExecutor] | None = None
_POOL_LOCK = threading.Lock()

INTEGRATION_THREADS_ENV = "GEARBENCH_INTEGRATION_THREADS"
"""Set to ``2`` to integrate on two helper threads beside the spectra instead of on the
analysing thread (the default, ``0``). With the compiled integration the threads shorten one
minute's analysis by only ~5-10 ms of wall time and cost 7-20 ms more CPU (hand-offs, the
helper threads' own heaps), so the default is inline; the numbers are the same either way."""


def _integration_pool() -> ThreadPoolExecutor | None:
    """The process's two integration threads, shared by every analyser (started once).

    None (integrate inline) unless :data:`INTEGRATION_THREADS_ENV` asks for threads. Starting
    two threads per analysis cost ~1 ms (more on a loaded machine); a job never submits
    another, so sharing cannot deadlock, and each analyser waits only for its own jobs. A
    forked child (whose copy of the pool has no threads) gets a new pool.
    """
    global _POOL
    if os.environ.get(INTEGRATION_THREADS_ENV, "0").strip() in ("", "0", "1"):
        return None
    with _POOL_LOCK:
        if _POOL is None or _POOL[0] != os.getpid():
            _POOL = (
                os.getpid(),
                ThreadPoolExecutor(max_workers=2, thread_name_prefix="gearbench-integrate"),
            )
        return _POOL[1]


class _Group:
    """One worker thread's channels: integrator and velocity/displacement moments."""

    def __init__(self, sl: slice, fs: float, s: AnalysisSettings) -> None:
        self.sl = sl
        self.n = sl.stop - sl.start
        self.fs = fs
        self.s = s
        self.vel = MomentAccumulator(self.n)
        self.disp = MomentAccumulator(self.n)
        self.reset()

    def reset(self) -> None:
        """A fresh integrator (after a gap the filters start again and settle again)."""
        self.integ = TimeIntegrator(
            self.n, self.fs, highpass_hz=self.s.highpass_hz, order=self.s.highpass_order
        )
        self.settle = self.integ.settle_samples()

    def integrate(self, x: NDArray[np.floating], n0: int) -> None:
        skip = max(0, self.settle - n0)
        nb = x.shape[1] - skip
        sums = self.integ.process_sums(x[self.sl], skip)  # no velocity/displacement arrays
        if sums is not None:
            if nb > 0:
                for acc, q in ((self.vel, sums[0]), (self.disp, sums[1])):
                    acc.merge_power_sums(nb, q[0], q[1], q[2], q[3])
            return
        v, d = self.integ.process(x[self.sl])
        if nb > 0:
            self.vel.update(v[:, skip:], higher=False)
            self.disp.update(d[:, skip:], higher=False)


#: Baseband samples (about 23 min at 186 Hz) above which the whole-record speed profile is
#: computed segment by segment while the record streams (bounded memory, see
#: :class:`processing.speed_profile.SegmentedBasebandProfile`); shorter records keep the
#: whole-record demodulation.
LONG_BASEBAND = 1 << 18


class Analyzer:
    """Analyse a stream block by block; :meth:`finish` gives the :class:`AnalysisResult`.

    Parameters
    ----------
    stream : StreamDescription
        Rate and channels of the blocks (and the tacho, if any). Each channel's
        ``full_scale_m_s2`` is its clipping level unless ``settings.clip_levels_m_s2`` is given;
        where it is unknown (None), flat tops are detected instead.
    teeth_pinion, teeth_gear : int
        Tooth numbers (pinion drives; speeds are pinion speeds).
    nominal_rpm : float, optional
        Expected pinion speed (rpm); narrows the mesh search to +-``speed_tolerance``.
        None: the speed is searched over ``settings.rpm_range``.
    settings : AnalysisSettings, optional

    Examples
    --------
    One streaming pass teed to the analysis and to other consumers:

    >>> from gearbench_core.stream import ChannelInfo, StreamDescription, make_block
    >>> import numpy as np
    >>> fs = 8192.0
    >>> stream = StreamDescription(fs, (ChannelInfo("pinion_x"),))
    >>> t = np.arange(int(8 * fs)) / fs
    >>> x = (20 * np.cos(2 * np.pi * 733.33 * t)).astype(np.float32)[None, :]
    >>> with Analyzer(stream, teeth_pinion=55, teeth_gear=75, nominal_rpm=800) as an:
    ...     for i in range(0, x.shape[1], 8192):
    ...         an.feed(make_block(stream, x[:, i : i + 8192], i, i // 8192))  # and a logger...
    ...     result = an.finish()
    >>> round(result.speed_rpm, 1)
    800.0
    """

    CHUNK = 65536  # samples processed per step (blocks are gathered up to this)

    def __init__(
        self,
        stream: StreamDescription,
        *,
        teeth_pinion: int,
        teeth_gear: int,
        nominal_rpm: float | None = None,
        settings: AnalysisSettings | None = None,
    ) -> None:
        s = settings or AnalysisSettings()
        fs = float(stream.fs_hz)
        names = stream.channel_names
        for name, z in (("teeth_pinion", teeth_pinion), ("teeth_gear", teeth_gear)):
            _req(
                isinstance(z, int | np.integer) and not isinstance(z, bool) and z > 0,
                name,
                z,
                "a positive integer",
            )
        if nominal_rpm is not None:
            _req(
                isinstance(nominal_rpm, int | float)
                and math.isfinite(nominal_rpm)
                and nominal_rpm > 0,
                "nominal_rpm",
                nominal_rpm,
                "> 0",
            )
            f_nom = teeth_pinion * nominal_rpm / 60.0
            if f_nom >= fs / 2:
                raise ProcessingError(
                    f"mesh frequency {f_nom:.6g} Hz ({teeth_pinion} teeth x {nominal_rpm:g} rpm) "
                    f"is above Nyquist ({fs / 2:g} Hz at fs = {fs:g} Hz): it cannot be measured"
                )
        if s.clip_levels_m_s2:
            _req(
                len(s.clip_levels_m_s2) == len(names),
                "clip_levels_m_s2",
                s.clip_levels_m_s2,
                f"one level per channel ({len(names)})",
            )
            levels = tuple(float(v) for v in s.clip_levels_m_s2)
        else:
            levels = tuple(
                math.inf if c.full_scale_m_s2 is None else float(c.full_scale_m_s2)
                for c in stream.channels
            )
        self.stream = stream
        self.fs = fs
        self.names = names
        self.nch = len(names)
        self.zp, self.zg = int(teeth_pinion), int(teeth_gear)
        self.nominal = None if nominal_rpm is None else float(nominal_rpm)
        self.s = s
        self.clip_levels = np.asarray(levels, dtype=np.float64)
        self.nperseg = round(s.segment_s * fs)
        _req(self.nperseg >= 16, "segment_s", s.segment_s, f">= 16 samples ({16 / fs:.3g} s)")
        from processing.analysis.lines import MeshPlan
        from processing.analysis.speed import search_band

        self.plan = MeshPlan(self.zp, self.zg, fs, s)
        band = search_band(self.plan, self.nominal)
        self.search_band = band
        self.spec = SpectrumAccumulator(
            (self.nch,),
            fs,
            nperseg=self.nperseg,
            overlap=s.overlap,
            window=s.window,
            track_band_hz=band if band[0] < band[1] else None,
        )
        self.acc_m = MomentAccumulator(self.nch)
        self._pool = _integration_pool()
        # two halves for the two integration threads; inline, all channels in one group: the
        # integration kernel runs four channels side by side (two halves of 4 channels would
        # leave half its lanes idle). Each channel's numbers are the same either way.
        half = (self.nch + 1) // 2 if self._pool is not None else self.nch
        self._groups = [
            _Group(sl, fs, s)
            for sl in (slice(0, half), slice(half, self.nch))
            if sl.stop > sl.start
        ]
        self.settle = self._groups[0].settle
        self.integration_method = self._groups[0].integ.method
        self.n = 0  # samples analysed
        self._since_restart = 0  # samples since the start or the last gap
        self._next_sample: int | None = None  # first_sample expected of the next block
        self.gaps: list[tuple[int, int]] = []  # (first missing sample, missing samples)
        self.clipped = np.zeros(self.nch, dtype=np.int64)
        self.tsa_target = round(s.tsa_s * fs)
        self.tsa_parts: list[NDArray[np.float64]] = []
        self.tsa_len = 0
        self.notices: list[Notice] = []
        self.tacho: TachoEdges | None = (
            TachoEdges(fs, stream.tacho.trigger_level_v) if stream.tacho is not None else None
        )
        self._pending: list[NDArray[np.floating]] = []
        self._pending_len = 0
        self._pending_first = 0  # stream index of the first pending sample
        # The whole record's mesh line, decimated (with a nominal speed: the band is known
        # before the first block): the tacho-less speed profile of the whole record.
        self.baseband: MeshBaseband | None = None
        # a long record's profile is computed segment by segment as the baseband streams
        self.long_profile: SegmentedBasebandProfile | None = None
        self.baseband_channel = -1
        self._baseband_band: tuple[float, float] | None = None
        if self.nominal is not None and stream.tacho is None:
            f_nom = self.zp * self.nominal / 60.0
            half_hz = f_nom * s.speed_tolerance + f_nom / max(self.zp, self.zg)
            if f_nom + half_hz < s.alias_free_fraction * fs:
                self._baseband_band = (f_nom, half_hz)
        self._finished = False

    # -- life cycle -------------------------------------------------------------------------
    def close(self) -> None:
        """Release the analyser (idempotent; the shared integration threads stay up)."""
        self._finished = True

    def __enter__(self) -> Analyzer:
        """The analyser itself; leaving the block closes it."""
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        """Stop the worker threads (the result, if finished, stays valid)."""
        self.close()

    # -- streaming --------------------------------------------------------------------------
    def feed(self, block: Block | NDArray[np.floating]) -> None:
        """Add the next block.

        Parameters
        ----------
        block : Block or ndarray, shape (n_channels, n_samples)
            A :class:`~gearbench_core.stream.Block` (its ``first_sample`` places it: a jump is
            a gap; its ``tacho`` feeds the speed profile), or a bare array taken as following
            the previous block directly (m/s^2).
        """
        if self._finished:
            raise ProcessingError("the analyser has finished: feed blocks before finish()")
        if isinstance(block, Block):
            x = block.data
            first = int(block.first_sample)
            tacho = block.tacho
        else:
            x = np.asarray(block)
            first = self._next_sample if self._next_sample is not None else 0
            tacho = None
        if x.ndim != 2 or x.shape[0] != self.nch:
            raise ProcessingError(
                f"blocks must have shape ({self.nch}, n_samples) for channels "
                f"{', '.join(self.names)}, got shape {x.shape}"
            )
        if x.dtype not in (np.float32, np.float64):
            x = x.astype(np.float64)
        if x.shape[1] == 0:
            return
        if self._next_sample is not None and first != self._next_sample:
            if first < self._next_sample:
                raise ProcessingError(
                    f"block at sample {first} overlaps or precedes the previous block (which "
                    f"ended before sample {self._next_sample}): blocks must come in order"
                )
            self._gap(self._next_sample, first - self._next_sample)
        self._next_sample = first + x.shape[1]
        if self.tacho is not None and tacho is not None:
            self.tacho.feed(tacho, first)
        if not self._pending:
            self._pending_first = first
        self._pending.append(x)
        self._pending_len += x.shape[1]
        if self._pending_len >= self.CHUNK:
            self._flush()

    def update(self, block: NDArray[np.floating]) -> None:
        """Old name of :meth:`feed` (kept for older callers)."""
        self.feed(block)

    def _gap(self, start: int, missing: int) -> None:
        self._flush()
        self.gaps.append((start, missing))
        self.spec.restart(missing)
        for g in self._groups:
            g.reset()
        self._since_restart = 0
        self.tsa_target = self.tsa_len  # the TSA needs one contiguous span: stop at the gap

    def _flush(self) -> None:
        if not self._pending:
            return
        parts = self._pending
        dtype = np.float32 if all(p.dtype == np.float32 for p in parts) else np.float64
        x: NDArray[np.floating] = (
            parts[0] if len(parts) == 1 else np.concatenate(parts, axis=1, dtype=dtype)
        )
        self._pending, self._pending_len = [], 0
        self._process(x)
        self._feed_baseband(x, self._pending_first)

    def _feed_baseband(self, x: NDArray[np.floating], first: int) -> None:
        """Mix the best channel's mesh band down (the channel is chosen on the first chunk)."""
        if self._baseband_band is None:
            return
        f_c, half = self._baseband_band
        if self.baseband is None:
            spec = np.abs(np.fft.rfft(x, axis=1)) ** 2
            f = np.fft.rfftfreq(x.shape[1], 1.0 / self.fs)
            band = np.abs(f - f_c) <= half
            if not band.any():
                self._baseband_band = None
                return
            self.baseband_channel = int(np.argmax(spec[:, band].max(axis=1)))
            self.baseband = MeshBaseband(self.fs, 1, f_c, half)
            self.long_profile = SegmentedBasebandProfile(
                self.fs / self.baseband.decimation,
                0.45 * min(self.plan.rates(f_c).values()),
                self.zp,
                LONG_BASEBAND,
                half,
            )
        c = self.baseband_channel
        self.baseband.feed(x[c : c + 1], first)
        if self.long_profile is not None:
            self.long_profile.feed(self.baseband)

    def _check_samples(
        self, x: NDArray[np.floating], lo: NDArray[np.floating], hi: NDArray[np.floating]
    ) -> None:
        """One clear error for non-finite or physically impossible samples."""
        if not (np.isfinite(hi).all() and np.isfinite(lo).all()):
            ch, i = np.argwhere(~np.isfinite(x))[0]
            raise ProcessingError(
                f"channel {self.names[ch]} has a NaN or infinite sample at index "
                f"{self.n + int(i)} ({(self.n + int(i)) / self.fs:.6g} s): refusing to analyse"
            )
        bound = np.minimum(ABSURD_M_S2, OVER_RANGE_FACTOR * self.clip_levels)
        big = np.maximum(np.abs(lo.astype(np.float64)), np.abs(hi.astype(np.float64)))
        bad = np.flatnonzero(big > bound)
        if bad.size:
            ch = int(bad[0])
            i = int(np.argmax(np.abs(x[ch]) > bound[ch]))
            why = (
                f"beyond {OVER_RANGE_FACTOR:g} x its input range (+-{self.clip_levels[ch]:.6g} "
                "m/s^2)"
                if math.isfinite(self.clip_levels[ch]) and bound[ch] < ABSURD_M_S2
                else f"beyond any accelerometer's range ({ABSURD_M_S2:g} m/s^2)"
            )
            raise ProcessingError(
                f"channel {self.names[ch]} has a sample of {float(x[ch, i]):.6g} m/s^2 at index "
                f"{self.n + i} ({(self.n + i) / self.fs:.6g} s), {why}: the data are corrupt; "
                "refusing to analyse"
            )

    def _process(self, x: NDArray[np.floating]) -> None:
        nb = x.shape[1]
        hi = x.max(axis=1)
        lo = x.min(axis=1)
        self._check_samples(x, lo, hi)
        n0 = self._since_restart
        if self._pool is None:  # one core per analysis: integrate here, before the spectra
            for g in self._groups:
                g.integrate(x, n0)
        jobs = (
            []
            if self._pool is None
            else [self._pool.submit(g.integrate, x, n0) for g in self._groups]
        )
        try:
            self.acc_m.update(x, extremes=(lo, hi))
            self._clip_check(x, lo, hi)
            self.spec.update(x)
            if self.tsa_len < self.tsa_target:
                take = min(nb, self.tsa_target - self.tsa_len)
                self.tsa_parts.append(np.array(x[:, :take], dtype=np.float64))
                self.tsa_len += take
        finally:
            for job in jobs:
                job.result()
        self.n += nb
        self._since_restart += nb

    def _clip_check(
        self, x: NDArray[np.floating], lo: NDArray[np.floating], hi: NDArray[np.floating]
    ) -> None:
        lv = self.clip_levels * 0.999
        for c in range(self.nch):
            if math.isfinite(lv[c]):
                if hi[c] >= lv[c] or lo[c] <= -lv[c]:  # rare: only then count
                    self.clipped[c] += int(np.count_nonzero(np.abs(x[c]) >= lv[c]))
                continue
            # No level known: a flat top, the block's extreme repeated (clipping holds the rail).
            if hi[c] <= lo[c]:
                continue
            for v in (hi[c], lo[c]):
                k = int(np.count_nonzero(x[c] == v))
                if k >= 3:
                    self.clipped[c] += k

    # -- the end ----------------------------------------------------------------------------
    def finish(self) -> AnalysisResult:
        """Analyse what was fed and return the result (the analyser cannot be fed after)."""
        if self._finished:
            raise ProcessingError("finish() was already called on this analyser")
        self._flush()
        self._finished = True
        try:
            return summarize(self)
        finally:
            self.close()
