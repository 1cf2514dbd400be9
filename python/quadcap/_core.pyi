"""
quadcap's C++ core (Eigen); the public API is the quadcap package
"""
from __future__ import annotations
import collections.abc
import numpy
import numpy.typing
import typing
__all__: list[str] = ['Actuation', 'AssessmentSettings', 'CertifiedMargin', 'ControllerSpec', 'ControllerType', 'EkfTuning', 'EpsilonSpec', 'FacetTable', 'FacetTableBuild', 'FitFamily', 'HealthSchedule', 'HoverReference', 'MAX_ROTORS', 'MULTILINEAR_MAX_ROTORS', 'PdGains', 'ReplayResult', 'ReplaySpec', 'RhoFit', 'RigidBody', 'ScenarioResult', 'ScenarioRun', 'ScenarioSpec', 'StepProfile', 'TrialBatch', 'TrialOutcome', 'acai', 'acai_batch', 'binomial', 'box_qp', 'cancel', 'initial_error', 'kalman_rank', 'lqr_control', 'pd_control', 'progress', 'recovery_degree', 'recovery_zonotope', 'reset_cancel', 'rk4_step', 'run_replay', 'run_trial', 'run_trials', 'signed_distance', 'state_derivative', 'state_jacobian', 'zero_order_hold', 'zonotope_margin']
class FacetTableBuild:
    """
    Where a table build's time went (wall seconds) and each phase's work.
    """
    @property
    def bounds(self) -> float:
        """
        pruning: per-rotor health bounds
        """
    @property
    def candidates(self) -> float:
        """
        pruning: the candidates' dominance
        """
    @property
    def enumeration(self) -> float:
        """
        planes visited and rows collected
        """
    @property
    def nodes(self) -> int:
        """
        prefixes of generators extended
        """
    @property
    def pairwise(self) -> float:
        """
        pruning: the survivors' dominance of each other
        """
    @property
    def planes(self) -> int:
        """
        planes that closed a hyperplane
        """
    @property
    def survivors(self) -> int:
        """
        pieces left after the candidates' dominance (-1: not run)
        """
    @property
    def sweeps(self) -> int:
        """
        sweeps of the bounds' propagation
        """
    @property
    def zonotope(self) -> float:
        """
        generators (before enumerating)
        """
class FacetTable:
    """
    Exact margins under rotor damage k in [0, 1]^m (docs/method.md §4.4; rotor i's column
    of B_f is scaled by k_i). margin(k) equals the direct recomputation (recovery_degree or acai with
    B_f diag(k)) for every k, zeros and outside points included; clipped_margin(k) is
    max(margin(k), 0) from the pruned affine pieces. Sizes: subsets (all), size (rows: the
    hyperplanes spanned by generators), pieces (after pruning).
    """
    @staticmethod
    def acai(B_f: typing.Annotated[numpy.typing.ArrayLike, numpy.float64, "[m, n]"], f_min: typing.Annotated[numpy.typing.ArrayLike, numpy.float64], f_max: typing.Annotated[numpy.typing.ArrayLike, numpy.float64], G: typing.Annotated[numpy.typing.ArrayLike, numpy.float64, "[m, 1]"]) -> FacetTable:
        """
        Table of ACAI(k) of G in {B_f diag(k) f}.
        """
    @staticmethod
    def recovery(A: typing.Annotated[numpy.typing.ArrayLike, numpy.float64, "[m, n]"], B: typing.Annotated[numpy.typing.ArrayLike, numpy.float64, "[m, n]"], B_f: typing.Annotated[numpy.typing.ArrayLike, numpy.float64, "[m, n]"], f_min: typing.Annotated[numpy.typing.ArrayLike, numpy.float64], f_max: typing.Annotated[numpy.typing.ArrayLike, numpy.float64], G: typing.Annotated[numpy.typing.ArrayLike, numpy.float64, "[m, 1]"], T: typing.SupportsFloat | typing.SupportsIndex, N: typing.SupportsInt | typing.SupportsIndex, threads: typing.SupportsInt | typing.SupportsIndex = 0, max_rows: typing.SupportsInt | typing.SupportsIndex = 4000000) -> FacetTable:
        """
        Table of rho_T(k) for x' = A x + B (B_f diag(k) f - G).
        """
    def __len__(self) -> int:
        ...
    def clipped_margin(self, k: typing.Annotated[numpy.typing.NDArray[numpy.float64], "[m, 1]"]) -> float:
        """
        max(margin(k), 0) from the pruned affine pieces (the paper's rho >= 0).
        """
    def clipped_margins(self, k: typing.Annotated[numpy.typing.ArrayLike, numpy.float64, "[m, n]"]) -> typing.Annotated[numpy.typing.NDArray[numpy.float64], "[m, 1]"]:
        """
        clipped_margin for each row of k (cases x m).
        """
    def margin(self, k: typing.Annotated[numpy.typing.NDArray[numpy.float64], "[m, 1]"]) -> float:
        """
        Toolbox-convention margin at rotor health k (equals the direct recomputation).
        """
    def margins(self, k: typing.Annotated[numpy.typing.ArrayLike, numpy.float64, "[m, n]"]) -> typing.Annotated[numpy.typing.NDArray[numpy.float64], "[m, 1]"]:
        """
        margin for each row of k (cases x m).
        """
    @property
    def build_profile(self) -> FacetTableBuild:
        """
        where the build's time went (FacetTableBuild)
        """
    @property
    def centre_offsets(self) -> typing.Annotated[numpy.typing.NDArray[numpy.float64], "[m, 1]"]:
        """
        b (size)
        """
    @property
    def centre_weights(self) -> typing.Annotated[numpy.typing.NDArray[numpy.float64], "[m, n]"]:
        """
        a (size x m)
        """
    @property
    def dimension(self) -> int:
        ...
    @property
    def health_high(self) -> typing.Annotated[numpy.typing.NDArray[numpy.float64], "[m, 1]"]:
        """
        per-rotor k above which the clipped margin is 0
        """
    @property
    def health_low(self) -> typing.Annotated[numpy.typing.NDArray[numpy.float64], "[m, 1]"]:
        """
        per-rotor k below which the clipped margin is 0
        """
    @property
    def pieces(self) -> int:
        """
        affine pieces kept for clipped_margin (of 2 x size)
        """
    @property
    def rotors(self) -> int:
        ...
    @property
    def size(self) -> int:
        """
        distinct rows kept
        """
    @property
    def subsets(self) -> float:
        """
        C(M, n-1), all subsets
        """
    @property
    def weights(self) -> typing.Annotated[numpy.typing.NDArray[numpy.float64], "[m, n]"]:
        """
        W (size x m)
        """
class CertifiedMargin:
    """
    FacetTable.margin(k) along a path of k from a few certified candidate rows per call
    (Lipschitz certificate; a full pass over the table only when it runs out).
    """
    def __call__(self, k: typing.Annotated[numpy.typing.NDArray[numpy.float64], "[m, 1]"]) -> float:
        """
        The exact margin at k (equal to table.margin(k)).
        """
    def __init__(self, table: FacetTable, candidates: typing.SupportsInt | typing.SupportsIndex = 24) -> None:
        ...
    def reset(self) -> None:
        """
        Forget the certificate.
        """
    @property
    def calls(self) -> int:
        ...
    @property
    def refills(self) -> list[int]:
        """
        refills per candidate level (level 0: full passes)
        """
class RigidBody:
    def __init__(self) -> None:
        ...
    @property
    def gravity(self) -> float:
        ...
    @gravity.setter
    def gravity(self, arg0: typing.SupportsFloat | typing.SupportsIndex) -> None:
        ...
    @property
    def inertia(self) -> typing.Annotated[numpy.typing.NDArray[numpy.float64], "[3, 1]"]:
        ...
    @inertia.setter
    def inertia(self, arg0: typing.Annotated[numpy.typing.ArrayLike, numpy.float64, "[3, 1]"]) -> None:
        ...
    @property
    def mass(self) -> float:
        ...
    @mass.setter
    def mass(self, arg0: typing.SupportsFloat | typing.SupportsIndex) -> None:
        ...
class PdGains:
    def __init__(self) -> None:
        ...
    @property
    def kd(self) -> typing.Annotated[numpy.typing.NDArray[numpy.float64], "[4, 1]"]:
        ...
    @kd.setter
    def kd(self, arg0: typing.Annotated[numpy.typing.ArrayLike, numpy.float64, "[4, 1]"]) -> None:
        ...
    @property
    def kp(self) -> typing.Annotated[numpy.typing.NDArray[numpy.float64], "[4, 1]"]:
        ...
    @kp.setter
    def kp(self, arg0: typing.Annotated[numpy.typing.ArrayLike, numpy.float64, "[4, 1]"]) -> None:
        ...
class HoverReference:
    def __init__(self) -> None:
        ...
    @property
    def h(self) -> float:
        ...
    @h.setter
    def h(self, arg0: typing.SupportsFloat | typing.SupportsIndex) -> None:
        ...
    @property
    def psi(self) -> float:
        ...
    @psi.setter
    def psi(self, arg0: typing.SupportsFloat | typing.SupportsIndex) -> None:
        ...
class ControllerType:
    """
    Members:
    
      pd
    
      lqr
    """
    __members__: typing.ClassVar[dict[str, ControllerType]]
    lqr: typing.ClassVar[ControllerType]
    pd: typing.ClassVar[ControllerType]
    @typing.overload
    def __eq__(self, other: ControllerType) -> bool:
        ...
    @typing.overload
    def __eq__(self, other: typing.Any) -> bool:
        ...
    def __getstate__(self) -> int:
        ...
    def __hash__(self) -> int:
        ...
    def __index__(self) -> int:
        ...
    def __init__(self, value: typing.SupportsInt | typing.SupportsIndex) -> None:
        ...
    def __int__(self) -> int:
        ...
    @typing.overload
    def __ne__(self, other: ControllerType) -> bool:
        ...
    @typing.overload
    def __ne__(self, other: typing.Any) -> bool:
        ...
    def __repr__(self) -> str:
        ...
    def __setstate__(self, state: typing.SupportsInt | typing.SupportsIndex) -> None:
        ...
    def __str__(self) -> str:
        ...
    @property
    def name(self) -> str:
        ...
    @property
    def value(self) -> int:
        ...
class ControllerSpec:
    gains: PdGains
    reference: HoverReference
    type: ControllerType
    def __init__(self) -> None:
        ...
    def control(self, body: RigidBody, x: typing.Annotated[numpy.typing.ArrayLike, numpy.float64, "[8, 1]"]) -> typing.Annotated[numpy.typing.NDArray[numpy.float64], "[4, 1]"]:
        ...
    def validate(self) -> None:
        ...
    @property
    def lqr_gain(self) -> typing.Annotated[numpy.typing.NDArray[numpy.float64], "[4, 8]"]:
        ...
    @lqr_gain.setter
    def lqr_gain(self, arg0: typing.Annotated[numpy.typing.ArrayLike, numpy.float64, "[4, 8]"]) -> None:
        ...
class Actuation:
    body: RigidBody
    def __init__(self) -> None:
        ...
    def validate(self) -> None:
        ...
    @property
    def B_f(self) -> typing.Annotated[numpy.typing.NDArray[numpy.float64], "[m, n]"]:
        ...
    @B_f.setter
    def B_f(self, arg0: typing.Annotated[numpy.typing.ArrayLike, numpy.float64, "[m, n]"]) -> None:
        ...
    @property
    def f_max(self) -> typing.Annotated[numpy.typing.NDArray[numpy.float64], "[m, 1]"]:
        ...
    @f_max.setter
    def f_max(self, arg0: typing.Annotated[numpy.typing.ArrayLike, numpy.float64, "[m, 1]"]) -> None:
        ...
    @property
    def f_min(self) -> typing.Annotated[numpy.typing.NDArray[numpy.float64], "[m, 1]"]:
        ...
    @f_min.setter
    def f_min(self, arg0: typing.Annotated[numpy.typing.ArrayLike, numpy.float64, "[m, 1]"]) -> None:
        ...
    @property
    def rotors(self) -> int:
        ...
class EkfTuning:
    def __init__(self) -> None:
        ...
    @property
    def fault(self) -> typing.Annotated[numpy.typing.NDArray[numpy.float64], "[4, 1]"]:
        ...
    @fault.setter
    def fault(self, arg0: typing.Annotated[numpy.typing.ArrayLike, numpy.float64, "[4, 1]"]) -> None:
        ...
    @property
    def initial(self) -> typing.Annotated[numpy.typing.NDArray[numpy.float64], "[12, 1]"]:
        ...
    @initial.setter
    def initial(self, arg0: typing.Annotated[numpy.typing.ArrayLike, numpy.float64, "[12, 1]"]) -> None:
        ...
    @property
    def measurement(self) -> typing.Annotated[numpy.typing.NDArray[numpy.float64], "[8, 1]"]:
        ...
    @measurement.setter
    def measurement(self, arg0: typing.Annotated[numpy.typing.ArrayLike, numpy.float64, "[8, 1]"]) -> None:
        ...
    @property
    def process(self) -> typing.Annotated[numpy.typing.NDArray[numpy.float64], "[4, 1]"]:
        ...
    @process.setter
    def process(self, arg0: typing.Annotated[numpy.typing.ArrayLike, numpy.float64, "[4, 1]"]) -> None:
        ...
class FitFamily:
    """
    Members:
    
      quadratic
    
      double_exponential
    
      fourier2
    
      multilinear
    """
    __members__: typing.ClassVar[dict[str, FitFamily]]
    double_exponential: typing.ClassVar[FitFamily]
    fourier2: typing.ClassVar[FitFamily]
    multilinear: typing.ClassVar[FitFamily]
    quadratic: typing.ClassVar[FitFamily]
    @typing.overload
    def __eq__(self, other: FitFamily) -> bool:
        ...
    @typing.overload
    def __eq__(self, other: typing.Any) -> bool:
        ...
    def __getstate__(self) -> int:
        ...
    def __hash__(self) -> int:
        ...
    def __index__(self) -> int:
        ...
    def __init__(self, value: typing.SupportsInt | typing.SupportsIndex) -> None:
        ...
    def __int__(self) -> int:
        ...
    @typing.overload
    def __ne__(self, other: FitFamily) -> bool:
        ...
    @typing.overload
    def __ne__(self, other: typing.Any) -> bool:
        ...
    def __repr__(self) -> str:
        ...
    def __setstate__(self, state: typing.SupportsInt | typing.SupportsIndex) -> None:
        ...
    def __str__(self) -> str:
        ...
    @property
    def name(self) -> str:
        ...
    @property
    def value(self) -> int:
        ...
class RhoFit:
    family: FitFamily
    def __call__(self, tau: typing.SupportsFloat | typing.SupportsIndex) -> float:
        ...
    def __init__(self) -> None:
        ...
    def at(self, k: typing.Annotated[numpy.typing.ArrayLike, numpy.float64, "[m, 1]"]) -> float:
        ...
    @property
    def coefficients(self) -> typing.Annotated[numpy.typing.NDArray[numpy.float64], "[6, 1]"]:
        ...
    @coefficients.setter
    def coefficients(self, arg0: typing.Annotated[numpy.typing.ArrayLike, numpy.float64, "[6, 1]"]) -> None:
        ...
    @property
    def grid(self) -> list[float]:
        ...
    @grid.setter
    def grid(self, arg0: collections.abc.Sequence[typing.SupportsFloat | typing.SupportsIndex]) -> None:
        ...
    @property
    def values(self) -> list[float]:
        ...
    @values.setter
    def values(self, arg0: collections.abc.Sequence[typing.SupportsFloat | typing.SupportsIndex]) -> None:
        ...
class AssessmentSettings:
    capability_from_exact: bool
    ekf: EkfTuning
    fit: RhoFit
    def __init__(self) -> None:
        ...
    def validate(self, rotors: typing.SupportsInt | typing.SupportsIndex) -> None:
        ...
    @property
    def epsilon(self) -> float:
        ...
    @epsilon.setter
    def epsilon(self, arg0: typing.SupportsFloat | typing.SupportsIndex) -> None:
        ...
    @property
    def guard_fraction(self) -> float:
        ...
    @guard_fraction.setter
    def guard_fraction(self, arg0: typing.SupportsFloat | typing.SupportsIndex) -> None:
        ...
    @property
    def margin(self) -> FacetTable:
        """
        FacetTable of the exact margin (None: no exact margin)
        """
    @margin.setter
    def margin(self, arg1: FacetTable) -> None:
        ...
    @property
    def state_scale(self) -> typing.Annotated[numpy.typing.NDArray[numpy.float64], "[8, 1]"]:
        ...
    @state_scale.setter
    def state_scale(self, arg0: typing.Annotated[numpy.typing.ArrayLike, numpy.float64, "[8, 1]"]) -> None:
        ...
    @property
    def tie_break(self) -> float:
        ...
    @tie_break.setter
    def tie_break(self, arg0: typing.SupportsFloat | typing.SupportsIndex) -> None:
        ...
class HealthSchedule:
    @typing.overload
    def __init__(self) -> None:
        ...
    @typing.overload
    def __init__(self, times: collections.abc.Sequence[typing.SupportsFloat | typing.SupportsIndex], health: collections.abc.Sequence[typing.SupportsFloat | typing.SupportsIndex]) -> None:
        ...
    def at(self, t: typing.SupportsFloat | typing.SupportsIndex) -> float:
        ...
    @property
    def health(self) -> list[float]:
        ...
    @health.setter
    def health(self, arg0: collections.abc.Sequence[typing.SupportsFloat | typing.SupportsIndex]) -> None:
        ...
    @property
    def times(self) -> list[float]:
        ...
    @times.setter
    def times(self, arg0: collections.abc.Sequence[typing.SupportsFloat | typing.SupportsIndex]) -> None:
        ...
class ScenarioSpec:
    actuation: Actuation
    assessment: AssessmentSettings
    controller: ControllerSpec
    def __init__(self) -> None:
        ...
    def validate(self) -> None:
        ...
    @property
    def attitude_limit(self) -> float:
        ...
    @attitude_limit.setter
    def attitude_limit(self, arg0: typing.SupportsFloat | typing.SupportsIndex) -> None:
        ...
    @property
    def dt(self) -> float:
        ...
    @dt.setter
    def dt(self, arg0: typing.SupportsFloat | typing.SupportsIndex) -> None:
        ...
    @property
    def duration(self) -> float:
        ...
    @duration.setter
    def duration(self, arg0: typing.SupportsFloat | typing.SupportsIndex) -> None:
        ...
    @property
    def faults(self) -> list[HealthSchedule]:
        ...
    @faults.setter
    def faults(self, arg0: collections.abc.Sequence[HealthSchedule]) -> None:
        ...
    @property
    def ground(self) -> float:
        ...
    @ground.setter
    def ground(self, arg0: typing.SupportsFloat | typing.SupportsIndex) -> None:
        ...
    @property
    def initial_state(self) -> typing.Annotated[numpy.typing.NDArray[numpy.float64], "[8, 1]"]:
        ...
    @initial_state.setter
    def initial_state(self, arg0: typing.Annotated[numpy.typing.ArrayLike, numpy.float64, "[8, 1]"]) -> None:
        ...
    @property
    def measurement_variance(self) -> typing.Annotated[numpy.typing.NDArray[numpy.float64], "[8, 1]"]:
        ...
    @measurement_variance.setter
    def measurement_variance(self, arg0: typing.Annotated[numpy.typing.ArrayLike, numpy.float64, "[8, 1]"]) -> None:
        ...
    @property
    def process_density(self) -> typing.Annotated[numpy.typing.NDArray[numpy.float64], "[4, 1]"]:
        ...
    @process_density.setter
    def process_density(self, arg0: typing.Annotated[numpy.typing.ArrayLike, numpy.float64, "[4, 1]"]) -> None:
        ...
    @property
    def steps(self) -> int:
        ...
class StepProfile:
    @property
    def capability(self) -> float:
        ...
    @property
    def dynamics(self) -> float:
        ...
    @property
    def ekf(self) -> float:
        ...
    @property
    def margin(self) -> float:
        ...
    @property
    def margin_worst(self) -> float:
        ...
    @property
    def rotor_health(self) -> float:
        ...
    @property
    def truth_margin(self) -> float:
        ...
class ScenarioResult:
    @property
    def capability(self) -> typing.Annotated[numpy.typing.NDArray[numpy.float64], "[m, 1]"]:
        ...
    @property
    def crash_reason(self) -> str:
        ...
    @property
    def crash_time(self) -> float:
        ...
    @property
    def d_hat(self) -> typing.Annotated[numpy.typing.NDArray[numpy.float64], "[m, n]"]:
        ...
    @property
    def f_c(self) -> typing.Annotated[numpy.typing.NDArray[numpy.float64], "[m, n]"]:
        ...
    @property
    def k(self) -> typing.Annotated[numpy.typing.NDArray[numpy.float64], "[m, n]"]:
        ...
    @property
    def k_hat(self) -> typing.Annotated[numpy.typing.NDArray[numpy.float64], "[m, n]"]:
        ...
    @property
    def margin_calls(self) -> int:
        ...
    @property
    def margin_refills(self) -> list[int]:
        ...
    @property
    def measurement_noise(self) -> typing.Annotated[numpy.typing.NDArray[numpy.float64], "[m, n]"]:
        ...
    @property
    def process_noise(self) -> typing.Annotated[numpy.typing.NDArray[numpy.float64], "[m, n]"]:
        ...
    @property
    def profile(self) -> StepProfile:
        ...
    @property
    def rho_exact(self) -> typing.Annotated[numpy.typing.NDArray[numpy.float64], "[m, 1]"]:
        ...
    @property
    def rho_fit(self) -> typing.Annotated[numpy.typing.NDArray[numpy.float64], "[m, 1]"]:
        ...
    @property
    def rho_true(self) -> typing.Annotated[numpy.typing.NDArray[numpy.float64], "[m, 1]"]:
        ...
    @property
    def time(self) -> typing.Annotated[numpy.typing.NDArray[numpy.float64], "[m, 1]"]:
        ...
    @property
    def x(self) -> typing.Annotated[numpy.typing.NDArray[numpy.float64], "[m, n]"]:
        ...
    @property
    def x_hat(self) -> typing.Annotated[numpy.typing.NDArray[numpy.float64], "[m, n]"]:
        ...
class ScenarioRun:
    def __init__(self, spec: ScenarioSpec, seed: typing.SupportsInt | typing.SupportsIndex, process_noise: typing.Annotated[numpy.typing.ArrayLike, numpy.float64, "[m, n]"] | None = None, measurement_noise: typing.Annotated[numpy.typing.ArrayLike, numpy.float64, "[m, n]"] | None = None, profile: bool = False) -> None:
        ...
    def advance(self, steps: typing.SupportsInt | typing.SupportsIndex) -> ScenarioResult:
        ...
    @property
    def done(self) -> bool:
        ...
    @property
    def steps(self) -> int:
        ...
    @property
    def steps_done(self) -> int:
        ...
class EpsilonSpec:
    actuation: Actuation
    controller: ControllerSpec
    def __init__(self) -> None:
        ...
    def validate(self) -> None:
        ...
    @property
    def attitude_limit(self) -> float:
        ...
    @attitude_limit.setter
    def attitude_limit(self, arg0: typing.SupportsFloat | typing.SupportsIndex) -> None:
        ...
    @property
    def dt(self) -> float:
        ...
    @dt.setter
    def dt(self, arg0: typing.SupportsFloat | typing.SupportsIndex) -> None:
        ...
    @property
    def horizon(self) -> float:
        ...
    @horizon.setter
    def horizon(self, arg0: typing.SupportsFloat | typing.SupportsIndex) -> None:
        ...
    @property
    def radius(self) -> float:
        ...
    @radius.setter
    def radius(self, arg0: typing.SupportsFloat | typing.SupportsIndex) -> None:
        ...
    @property
    def steps(self) -> int:
        ...
    @property
    def tolerance(self) -> float:
        ...
    @tolerance.setter
    def tolerance(self, arg0: typing.SupportsFloat | typing.SupportsIndex) -> None:
        ...
class TrialOutcome:
    @property
    def crashed(self) -> bool:
        ...
    @property
    def final_error(self) -> typing.Annotated[numpy.typing.NDArray[numpy.float64], "[8, 1]"]:
        ...
class TrialBatch:
    @property
    def crashed(self) -> typing.Annotated[numpy.typing.NDArray[numpy.bool], "[m, 1]"]:
        ...
    @property
    def final_error(self) -> typing.Annotated[numpy.typing.NDArray[numpy.float64], "[m, 8]"]:
        ...
    @property
    def final_error_norm(self) -> typing.Annotated[numpy.typing.NDArray[numpy.float64], "[m, 1]"]:
        ...
    @property
    def first(self) -> int:
        ...
    @property
    def initial_error(self) -> typing.Annotated[numpy.typing.NDArray[numpy.float64], "[m, 8]"]:
        ...
    @property
    def success(self) -> typing.Annotated[numpy.typing.NDArray[numpy.bool], "[m, 1]"]:
        ...
    @property
    def successes(self) -> int:
        ...
class ReplaySpec:
    actuation: Actuation
    assessment: AssessmentSettings
    def __init__(self) -> None:
        ...
    def validate(self) -> None:
        ...
    @property
    def dt(self) -> float:
        ...
    @dt.setter
    def dt(self, arg0: typing.SupportsFloat | typing.SupportsIndex) -> None:
        ...
    @property
    def follow_commands(self) -> bool:
        """
        d moves with the commands at the estimated health (False: the paper's random walk alone)
        """
    @follow_commands.setter
    def follow_commands(self, arg0: bool) -> None:
        ...
    @property
    def smooth(self) -> bool:
        """
        Also the fixed-interval smoothed estimate (False: those series are empty)
        """
    @smooth.setter
    def smooth(self, arg0: bool) -> None:
        ...
class ReplayResult:
    @property
    def capability(self) -> typing.Annotated[numpy.typing.NDArray[numpy.float64], "[m, 1]"]:
        ...
    @property
    def capability_smooth(self) -> typing.Annotated[numpy.typing.NDArray[numpy.float64], "[m, 1]"]:
        ...
    @property
    def d_hat(self) -> typing.Annotated[numpy.typing.NDArray[numpy.float64], "[m, n]"]:
        ...
    @property
    def d_smooth(self) -> typing.Annotated[numpy.typing.NDArray[numpy.float64], "[m, n]"]:
        ...
    @property
    def failure_time(self) -> float:
        ...
    @property
    def innovation(self) -> typing.Annotated[numpy.typing.NDArray[numpy.float64], "[m, n]"]:
        ...
    @property
    def innovation_variance(self) -> typing.Annotated[numpy.typing.NDArray[numpy.float64], "[m, n]"]:
        ...
    @property
    def k_hat(self) -> typing.Annotated[numpy.typing.NDArray[numpy.float64], "[m, n]"]:
        ...
    @property
    def k_smooth(self) -> typing.Annotated[numpy.typing.NDArray[numpy.float64], "[m, n]"]:
        ...
    @property
    def k_std(self) -> typing.Annotated[numpy.typing.NDArray[numpy.float64], "[m, n]"]:
        ...
    @property
    def k_std_smooth(self) -> typing.Annotated[numpy.typing.NDArray[numpy.float64], "[m, n]"]:
        ...
    @property
    def rho_exact(self) -> typing.Annotated[numpy.typing.NDArray[numpy.float64], "[m, 1]"]:
        ...
    @property
    def rho_exact_smooth(self) -> typing.Annotated[numpy.typing.NDArray[numpy.float64], "[m, 1]"]:
        ...
    @property
    def rho_fit(self) -> typing.Annotated[numpy.typing.NDArray[numpy.float64], "[m, 1]"]:
        ...
    @property
    def rho_fit_smooth(self) -> typing.Annotated[numpy.typing.NDArray[numpy.float64], "[m, 1]"]:
        ...
    @property
    def smoothing_seconds(self) -> float:
        """
        Wall time of the backward pass alone, s (0 without smoothing)
        """
    @property
    def x_error(self) -> typing.Annotated[numpy.typing.NDArray[numpy.float64], "[m, n]"]:
        ...
    @property
    def x_error_smooth(self) -> typing.Annotated[numpy.typing.NDArray[numpy.float64], "[m, n]"]:
        ...
    @property
    def x_hat(self) -> typing.Annotated[numpy.typing.NDArray[numpy.float64], "[m, n]"]:
        ...
    @property
    def x_smooth(self) -> typing.Annotated[numpy.typing.NDArray[numpy.float64], "[m, n]"]:
        ...
def acai(B_f: typing.Annotated[numpy.typing.NDArray[numpy.float64], "[m, n]", "flags.c_contiguous"], f_min: typing.Annotated[numpy.typing.ArrayLike, numpy.float64], f_max: typing.Annotated[numpy.typing.ArrayLike, numpy.float64], G: typing.Annotated[numpy.typing.NDArray[numpy.float64], "[m, 1]"]) -> float:
    ...
def acai_batch(B_f: typing.Annotated[numpy.typing.NDArray[numpy.float64], "[m, n]", "flags.c_contiguous"], f_min: typing.Annotated[numpy.typing.ArrayLike, numpy.float64], f_max: typing.Annotated[numpy.typing.ArrayLike, numpy.float64], G: typing.Annotated[numpy.typing.NDArray[numpy.float64], "[m, 1]"], efficiencies: typing.Annotated[numpy.typing.NDArray[numpy.float64], "[m, n]", "flags.c_contiguous"]) -> typing.Annotated[numpy.typing.NDArray[numpy.float64], "[m, 1]"]:
    ...
def binomial(n: typing.SupportsInt | typing.SupportsIndex, k: typing.SupportsInt | typing.SupportsIndex) -> float:
    ...
def box_qp(h: typing.Annotated[numpy.typing.ArrayLike, numpy.float64, "[m, n]"], r: typing.Annotated[numpy.typing.ArrayLike, numpy.float64, "[m, 1]"], lo: typing.Annotated[numpy.typing.ArrayLike, numpy.float64, "[m, 1]"], hi: typing.Annotated[numpy.typing.ArrayLike, numpy.float64, "[m, 1]"], start: typing.Annotated[numpy.typing.ArrayLike, numpy.float64, "[m, 1]"], state: collections.abc.Sequence[typing.SupportsInt | typing.SupportsIndex]) -> tuple[typing.Annotated[numpy.typing.NDArray[numpy.float64], "[m, 1]"], list[int]]:
    ...
def cancel() -> None:
    """
    Asks the running C++ loops to stop (they raise KeyboardInterrupt).
    """
def initial_error(seed: typing.SupportsInt | typing.SupportsIndex, trial: typing.SupportsInt | typing.SupportsIndex, radius: typing.SupportsFloat | typing.SupportsIndex) -> typing.Annotated[numpy.typing.NDArray[numpy.float64], "[8, 1]"]:
    ...
def kalman_rank(A: typing.Annotated[numpy.typing.NDArray[numpy.float64], "[m, n]", "flags.c_contiguous"], B: typing.Annotated[numpy.typing.NDArray[numpy.float64], "[m, n]", "flags.c_contiguous"]) -> int:
    ...
def lqr_control(body: RigidBody, K: typing.Annotated[numpy.typing.ArrayLike, numpy.float64, "[4, 8]"], reference: HoverReference, x: typing.Annotated[numpy.typing.ArrayLike, numpy.float64, "[8, 1]"]) -> typing.Annotated[numpy.typing.NDArray[numpy.float64], "[4, 1]"]:
    ...
def pd_control(body: RigidBody, gains: PdGains, reference: HoverReference, x: typing.Annotated[numpy.typing.ArrayLike, numpy.float64, "[8, 1]"]) -> typing.Annotated[numpy.typing.NDArray[numpy.float64], "[4, 1]"]:
    ...
def progress() -> int:
    """
    Units (trials, steps) finished by the long loops since reset_cancel().
    """
def recovery_degree(A: typing.Annotated[numpy.typing.ArrayLike, numpy.float64, "[m, n]"], B: typing.Annotated[numpy.typing.ArrayLike, numpy.float64, "[m, n]"], B_f: typing.Annotated[numpy.typing.ArrayLike, numpy.float64, "[m, n]"], f_min: typing.Annotated[numpy.typing.ArrayLike, numpy.float64], f_max: typing.Annotated[numpy.typing.ArrayLike, numpy.float64], G: typing.Annotated[numpy.typing.ArrayLike, numpy.float64, "[m, 1]"], T: typing.SupportsFloat | typing.SupportsIndex, N: typing.SupportsInt | typing.SupportsIndex, threads: typing.SupportsInt | typing.SupportsIndex = 0) -> float:
    """
    rho_T, toolbox-convention margin of the origin in the N-step recoverable set.
    """
def recovery_zonotope(A: typing.Annotated[numpy.typing.ArrayLike, numpy.float64, "[m, n]"], B: typing.Annotated[numpy.typing.ArrayLike, numpy.float64, "[m, n]"], B_f: typing.Annotated[numpy.typing.ArrayLike, numpy.float64, "[m, n]"], f_min: typing.Annotated[numpy.typing.ArrayLike, numpy.float64], f_max: typing.Annotated[numpy.typing.ArrayLike, numpy.float64], G: typing.Annotated[numpy.typing.ArrayLike, numpy.float64, "[m, 1]"], T: typing.SupportsFloat | typing.SupportsIndex, N: typing.SupportsInt | typing.SupportsIndex) -> tuple[typing.Annotated[numpy.typing.NDArray[numpy.float64], "[m, n]"], typing.Annotated[numpy.typing.NDArray[numpy.float64], "[m, 1]"]]:
    """
    (generators n x N*m, centre n) of the N-step recoverable set; rotor i's generators are columns i*N .. i*N+N-1.
    """
def reset_cancel() -> None:
    """
    Clears the cancellation flag and the progress count before a new call.
    """
def rk4_step(body: RigidBody, x: typing.Annotated[numpy.typing.ArrayLike, numpy.float64, "[8, 1]"], u: typing.Annotated[numpy.typing.ArrayLike, numpy.float64, "[4, 1]"], dt: typing.SupportsFloat | typing.SupportsIndex) -> typing.Annotated[numpy.typing.NDArray[numpy.float64], "[8, 1]"]:
    ...
def run_replay(spec: ReplaySpec, measured: typing.Annotated[numpy.typing.NDArray[numpy.float64], "[m, n]", "flags.c_contiguous"], thrust: typing.Annotated[numpy.typing.NDArray[numpy.float64], "[m, n]", "flags.c_contiguous"], reference: typing.Annotated[numpy.typing.ArrayLike, numpy.float64, "[m, n]"] | None = None, walk: typing.Annotated[numpy.typing.ArrayLike, numpy.float64, "[m, n]"] | None = None) -> ReplayResult:
    """
    The assessment driven by measured states (N x 8) and thrust commands (N x m, N); reference: N x 8 set-points of P (NaN: level flight along the estimate), or None; walk: N x m factors on each rotor's share of the fault walk R_d, or None (all 1).
    """
def run_trial(spec: EpsilonSpec, e0: typing.Annotated[numpy.typing.ArrayLike, numpy.float64, "[8, 1]"]) -> TrialOutcome:
    ...
def run_trials(spec: EpsilonSpec, seed: typing.SupportsInt | typing.SupportsIndex, first: typing.SupportsInt | typing.SupportsIndex, count: typing.SupportsInt | typing.SupportsIndex, threads: typing.SupportsInt | typing.SupportsIndex = 0) -> TrialBatch:
    ...
def signed_distance(B_f: typing.Annotated[numpy.typing.NDArray[numpy.float64], "[m, n]", "flags.c_contiguous"], f_min: typing.Annotated[numpy.typing.ArrayLike, numpy.float64], f_max: typing.Annotated[numpy.typing.ArrayLike, numpy.float64], G: typing.Annotated[numpy.typing.NDArray[numpy.float64], "[m, 1]"]) -> float:
    ...
def state_derivative(body: RigidBody, x: typing.Annotated[numpy.typing.ArrayLike, numpy.float64, "[8, 1]"], u: typing.Annotated[numpy.typing.ArrayLike, numpy.float64, "[4, 1]"]) -> typing.Annotated[numpy.typing.NDArray[numpy.float64], "[8, 1]"]:
    ...
def state_jacobian(body: RigidBody, x: typing.Annotated[numpy.typing.ArrayLike, numpy.float64, "[8, 1]"], u: typing.Annotated[numpy.typing.ArrayLike, numpy.float64, "[4, 1]"]) -> typing.Annotated[numpy.typing.NDArray[numpy.float64], "[8, 8]"]:
    ...
def zero_order_hold(A: typing.Annotated[numpy.typing.ArrayLike, numpy.float64, "[m, n]"], B: typing.Annotated[numpy.typing.ArrayLike, numpy.float64, "[m, n]"], dt: typing.SupportsFloat | typing.SupportsIndex) -> tuple[typing.Annotated[numpy.typing.NDArray[numpy.float64], "[m, n]"], typing.Annotated[numpy.typing.NDArray[numpy.float64], "[m, n]"]]:
    """
    (Ad, Bd) = zero-order-hold discretisation of x' = A x + B u with step dt.
    """
def zonotope_margin(generators: typing.Annotated[numpy.typing.ArrayLike, numpy.float64, "[m, n]"], centre: typing.Annotated[numpy.typing.ArrayLike, numpy.float64, "[m, 1]"], point: typing.Annotated[numpy.typing.ArrayLike, numpy.float64, "[m, 1]"], threads: typing.SupportsInt | typing.SupportsIndex = 0) -> float:
    """
    Toolbox-convention margin of point in the zonotope centre + generators [-1, 1]^M.
    """
MAX_ROTORS: int = 16
MULTILINEAR_MAX_ROTORS: int = 12
