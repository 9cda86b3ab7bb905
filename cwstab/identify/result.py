"""Settings and result types of identification (frozen dataclasses)."""

from __future__ import annotations

from dataclasses import dataclass, field

from cwstab.errors import ConfigError
from cwstab.identify.noise_logs import NoiseResult
from cwstab.identify.uncertainty import CorrTest
from cwstab.model import RollModel
from cwstab.validate import FloatArray, check_choice, check_int, check_scalar

METHODS = ("output-error", "inverse-dynamics")
INITIAL_MODES = ("auto", "rest", "free")


@dataclass(frozen=True)
class IdentSettings:
    """How to identify."""

    method: str = "output-error"
    """``"output-error"`` (simulate and fit the roll; the default) or ``"inverse-dynamics"``
    (fit the equation of motion; for integrating axes logged in closed loop)."""
    delay: float | None = None
    """Fixed input delay Td, s, instead of fitting it (``--delay``)."""
    max_delay_s: float | None = None
    """Largest delay searched, s (``None``: a third of the longest estimation log, scale-free)."""
    coulomb: bool = False
    """Add Coulomb friction ``Fc·sign(θ')`` and a constant torque offset (inverse dynamics only)."""
    stiffness: bool = True
    """Estimate K; ``False`` fixes K = 0 (inverse dynamics only; output error bounds K >= 0 anyway)."""
    id_cutoff_hz: float | None = None
    """Low-pass cut-off of the inverse-dynamics derivatives, Hz (default: see invdyn)."""
    bootstrap: int = 0
    """Residual-bootstrap replicates (0 = none)."""
    seed: int = 0
    """Seed of the bootstrap."""
    lags: int = 25
    """Lags of the residual correlation tests."""
    arm_m: float = 5.5
    """Arm of weight columns, m (the wing's d/2); used by the loader."""
    initial: str = "auto"
    """Initial condition of each log: ``"rest"`` (at rest, no torque before the first sample: a log that
    starts at a step), ``"free"`` (initial angle and rate fitted) or ``"auto"`` (rest when the first samples
    are flat within the noise)."""
    lag: str = "auto"
    """Motor lag Tm: ``"auto"`` (fitted with Td when a motor command changes; kept only if identified) or ``"off"``."""
    max_lag_s: float | None = None
    """Largest motor lag searched, s (``None``: half of ``max(Td, 1/ωn)`` of the start, 0.5 s on the wing)."""
    block_hz: float = 200.0
    """Residual rate of high-rate logs, Hz: logs faster than this are compared on block means."""
    offset: str = "auto"
    """Sensor offset per log: ``"free"`` (fitted), ``"zero"`` (the sensor reads 0 at rest: needs a start at rest)
    or ``"auto"`` (zero with an explicit ``--initial rest`` when the first samples read 0, else free)."""
    allow_short: bool = False
    """Accept a log shorter than two time constants of the slowest mode plus Td (``--allow-short``): the
    "too short for the dynamics" refusal becomes a note (the intervals then show what the log can tell)."""
    covariance: str = "auto"
    """Parameter covariance: ``"auto"`` (i.i.d. when the residuals are white, else the Newey–West HAC sandwich)
    or ``"iid"`` (always ``s²(JᵀJ)⁻¹``)."""
    unit_check: bool = True
    """Refuse a fit whose J, K, B are all about 57.3× off :attr:`reference` (a degree/radian mix-up)."""
    reference: RollModel = field(default_factory=RollModel.nominal)
    """Reference wing of the unit check."""

    def __post_init__(self) -> None:
        check_choice("method", self.method, METHODS)
        if self.delay is not None:
            check_scalar("delay", self.delay, low=0.0, high=60.0)
        if self.max_delay_s is not None:
            check_scalar("max_delay_s", self.max_delay_s, low=0.0, low_open=True, high=1e6)
        check_choice("initial", self.initial, INITIAL_MODES)
        check_choice("lag", self.lag, ("auto", "off"))
        check_choice("offset", self.offset, ("auto", "free", "zero"))
        check_choice("covariance", self.covariance, ("auto", "iid", "newey-west"))
        if self.offset == "zero" and self.initial == "free":
            raise ConfigError(
                "--offset zero conflicts with --initial free: the sensor's zero is the rest position at the first "
                "sample; use --initial rest (or auto) with --offset zero, or --offset free"
            )
        if self.offset == "zero" and self.method == "inverse-dynamics":
            raise ConfigError("--offset: only with method 'output-error' (inverse dynamics fits no roll offset)")
        if self.max_lag_s is not None:
            check_scalar("max_lag_s", self.max_lag_s, low=0.0, low_open=True, high=1e6)
        check_scalar("block_hz", self.block_hz, low=10.0, high=1e5)
        if self.id_cutoff_hz is not None:
            check_scalar("id_cutoff_hz", self.id_cutoff_hz, low=0.0, low_open=True)
        check_int("bootstrap", self.bootstrap, low=0, high=10000)
        check_int("seed", self.seed, low=0)
        check_int("lags", self.lags, low=1, high=1000)
        check_scalar("arm_m", self.arm_m, low=0.0, low_open=True)
        if self.method == "output-error" and (self.coulomb or not self.stiffness):
            raise ConfigError("coulomb / no-stiffness: only with method 'inverse-dynamics'")


@dataclass(frozen=True)
class ParamEstimate:
    """One estimated parameter with its uncertainty (SI units).

    ``low``/``high`` is the 95 % interval from the Jacobian (on the log scale for J and B);
    ``boot_*`` the residual-bootstrap standard error and its interval ``value ± 1.96·se*`` when run.
    """

    name: str
    value: float
    stderr: float
    low: float
    high: float
    unit: str
    boot_stderr: float | None = None
    boot_low: float | None = None
    boot_high: float | None = None


@dataclass(frozen=True)
class LogFit:
    """Fit quality on one log.

    ``quantity`` is what the fit % is on: ``"roll"`` (output error, simulated from the initial
    state) or ``"torque"`` (inverse dynamics: predicted vs measured filtered torque).
    """

    name: str
    path: str
    sha256: str
    role: str
    n: int
    Ts: float
    quantity: str
    fit_pct: float
    rms_resid: float
    whiteness: CorrTest
    independence: CorrTest | None
    initial_state: tuple[float, float, float] | None = None


@dataclass(frozen=True, eq=False)
class Trace:
    """Measured and fitted signal of one log, for plots."""

    name: str
    role: str
    quantity: str
    t: FloatArray
    y: FloatArray
    yhat: FloatArray


@dataclass(frozen=True, eq=False)
class IdentResult:
    """Everything ``cwstab identify`` found.

    ``model.Td`` is ``None`` when the delay was not identifiable (``identifiability["Td"]`` says why).
    """

    model: RollModel
    method: str
    params: tuple[ParamEstimate, ...]
    fits: tuple[LogFit, ...]
    identifiability: dict[str, str]
    notes: tuple[str, ...] = ()
    extra: tuple[ParamEstimate, ...] = ()
    traces: tuple[Trace, ...] = ()
    residual_sigma: float = 0.0
    elapsed_s: float = 0.0
    settings: IdentSettings = field(default_factory=IdentSettings)
    covariance: tuple[tuple[str, ...], FloatArray] | None = None
    """Joint covariance of the identified physical parameters ``(names, matrix)``, SI units, names in the
    order J, K, B, Td, Tm (only those identified); written to ``[covariance]`` of model.toml."""
    sources: dict[str, dict[str, object]] = field(default_factory=dict)
    uncertainty: dict[str, object] = field(default_factory=dict)
    """Which covariance the intervals use and why (``method``, ``reason``, ``bandwidth``): ``[uncertainty]``."""
    """Per log path: what the import found (flight logs: topics, rates, armed spans, parameters)."""
    noise: NoiseResult | None = None
    """The sensor noise identified from the estimation logs (:mod:`cwstab.identify.noise_logs`): ``[noise]``."""

    @property
    def usable(self) -> bool:
        """False when J, K or B is not identified (the reasons are in :attr:`identifiability`)."""
        return not any(self.identifiability.get(k, "").startswith("not identified") for k in ("J", "K", "B"))

    def param(self, name: str) -> ParamEstimate:
        """The estimate called ``name`` (J, K, B, Td, or an extra such as Fc)."""
        for p in (*self.params, *self.extra):
            if p.name == name:
                return p
        raise KeyError(name)
