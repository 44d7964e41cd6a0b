"""The bench a recording is predicted on: its bench model at its operating point.

A recording is predicted from its own bench description: a :class:`models.bench.BenchParams`
given by the user (``gearbench validate REC --bench bench.toml``), else the default bench
(:class:`~models.bench.BenchParams` defaults: the synthetic NI-9234's, healthy), which is what
a synthetic recording was generated with. The synthetic source's configuration is never used.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import NDArray

from gearbench.config import load_toml
from gearbench.errors import UsageError
from models.bench import BenchModel, BenchParams, Modulation
from models.errors import ModelError
from models.geometry import GearPair, OperatingPoint
from models.lumped import LumpedParams, seed_bench_params

if TYPE_CHECKING:
    from acquisition.contracts import RunMetadata
    from gearbench_core.stream import StreamDescription

#: Sidebands per shaft and side predicted around each mesh harmonic.
N_SIDEBANDS = 3
#: Harmonic-balance order of the lumped model.
MODEL_HARMONICS = 32


@dataclass(frozen=True, eq=False)
class PredictionBench:
    """A recording's bench model at its operating point, and what the predictions share.

    Parameters
    ----------
    model : BenchModel
        The bench (transfer, modulation, card) with the recording's channels and rate.
    operating_point : OperatingPoint
        Speed and load the models are solved at.
    lumped : LumpedParams
        The lumped parameters of the bench (support stiffness and damping for models that have
        none, the mean mesh stiffness of the run-out modulation depth).
    n_harmonics : int
        Mesh harmonics h1..h<n> predicted (those below the Nyquist frequency).
    description : str
        Where the bench description came from (for the report).
    """

    model: BenchModel
    operating_point: OperatingPoint
    lumped: LumpedParams = field(default_factory=seed_bench_params)
    n_harmonics: int = 3
    n_sidebands: int = N_SIDEBANDS
    model_harmonics: int = MODEL_HARMONICS
    description: str = "default bench"
    _cache: dict[str, object] = field(default_factory=dict, init=False, repr=False)

    @property
    def pair(self) -> GearPair:
        """The gear pair."""
        return self.model.pair

    @property
    def pinion_hz(self) -> float:
        """Pinion shaft rate f_p at the operating point (Hz)."""
        return self.operating_point.speed_rpm / 60.0

    @property
    def mesh_frequency_hz(self) -> float:
        """f_m at the operating point (Hz)."""
        return self.pair.mesh_frequency_hz(self.operating_point.speed_rpm)

    def modulation(self) -> Modulation:
        """Run-out/fault modulation at the operating point (every contributing harmonic).

        The depth uses the bench's loop stiffness (the teeth in series with the drive line,
        ``BenchModel.loop_stiffness_n_per_m``), the same for every model predicted on this
        bench (computed once).
        """
        if "modulation" not in self._cache:
            eps = self.model.params.speed_fluctuation
            n_all = self.model.n_harmonics(self.pinion_hz * (1.0 - eps), self.model_harmonics)
            self._cache["modulation"] = self.model.modulation(self.operating_point, n_all)
        mod = self._cache["modulation"]
        assert isinstance(mod, Modulation)
        return mod

    def coefficients(self) -> tuple[NDArray[np.complex128], ...]:
        """The modulation's Fourier coefficients per harmonic (computed once)."""
        if "coefficients" not in self._cache:
            self._cache["coefficients"] = self.model.modulation_coefficients(
                self.modulation(), self.n_sidebands
            )
        coefs = self._cache["coefficients"]
        assert isinstance(coefs, tuple)
        return coefs

    def forget_coefficients(self) -> None:
        """Drop the cached :meth:`coefficients` (computed again if asked for).

        They are a complex grid per harmonic (10.5 MB for the seed's pair), kept for repeated
        evaluations (calibration); a ``validate`` drops them once its models have run, before
        its peak (docs/endurance.md).
        """
        self._cache.pop("coefficients", None)


STIFFNESS_SOURCES: tuple[str, ...] = ("seed", "geometry")
"""Mesh stiffness sources of the lumped prediction (:func:`lumped_params_for`)."""


def lumped_params_for(stiffness: str = "seed", pair: GearPair | None = None) -> LumpedParams:
    """The lumped parameters a prediction uses for a stiffness source.

    Parameters
    ----------
    stiffness : {"seed", "geometry"}
        ``"seed"``: the seed-bench preset (harmonic k_m = (6 + cos w_m t) 1e7 N/m);
        ``"geometry"``: the same preset with ``stiffness_model="geometry"`` (the potential-energy
        TVMS of ``pair``, ``docs/tvms.md``).
    pair : GearPair or None
        The pair whose TVMS mean is recorded in the params (default ``GearPair()``).

    Returns
    -------
    LumpedParams

    Raises
    ------
    UsageError
        An unknown source.
    """
    if stiffness not in STIFFNESS_SOURCES:
        raise UsageError(
            f"stiffness must be one of {', '.join(STIFFNESS_SOURCES)}, got {stiffness!r}"
        )
    if stiffness == "seed":
        return seed_bench_params()
    from models.tvms_lumped import geometric_params

    return geometric_params(pair=pair)


def load_bench_params(path: str | Path) -> BenchParams:
    """A bench description from a TOML file (``docs/validation.md`` shows one).

    Raises
    ------
    UsageError
        The file is missing, not TOML, or has an unknown key or a bad value (named).
    """
    p = Path(path)
    if not p.is_file():
        raise UsageError(f"--bench: no such file {p}")
    try:
        return load_toml(BenchParams, p)
    except ModelError as exc:
        raise UsageError(f"{p}: {exc}") from None


def bench_for_recording(
    metadata: RunMetadata,
    stream: StreamDescription,
    params: BenchParams | None = None,
    *,
    description: str | None = None,
    lumped: LumpedParams | None = None,
) -> PredictionBench:
    """The bench the models are predicted on for a recording.

    Parameters
    ----------
    metadata : RunMetadata
        Gear pair and operating point of the recording.
    stream : StreamDescription
        Channels and sample rate.
    params : BenchParams or None
        The recording's bench description; None: the default bench (healthy), which a
        synthetic recording was generated with.
    description : str or None
        Where ``params`` came from (e.g. the TOML file), for the report.
    lumped : LumpedParams or None
        The lumped parameters of the predictions (default: the seed-bench preset;
        :func:`lumped_params_for` gives the geometric stiffness).

    Raises
    ------
    UsageError
        A channel maps to no model DOF, or the rate is too low for the mesh frequency.
    """
    given = params is not None
    bench_params = params if params is not None else BenchParams()
    if not given and bench_params.fault != "healthy":  # pragma: no cover - defaults are healthy
        bench_params = replace(bench_params, fault="healthy")
    try:
        model = BenchModel(bench_params, metadata.gear_pair, stream.channels, stream.fs_hz)
        op = metadata.operating_point
        f_m = metadata.gear_pair.mesh_frequency_hz(op.speed_rpm)
        n_h = max(1, min(MODEL_HARMONICS, math.floor(0.5 * stream.fs_hz / f_m)))
        bench = PredictionBench(
            model,
            op,
            lumped=seed_bench_params() if lumped is None else lumped,
            n_harmonics=n_h,
            description=description
            or ("bench description given" if given else "default bench (healthy)"),
        )
        bench.modulation()  # a bad combination (run-out vs load) fails here, by name
    except ModelError as exc:
        raise UsageError(f"bench model: {exc}") from None
    return bench
