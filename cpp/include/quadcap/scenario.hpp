// The 1 kHz real-time assessment loop (docs/method.md §5, 7): truth dynamics with rotor damage
// and noise, PD control and allocation, the fault EKF, rotor health k_hat, rho_hat (fitted surrogate and
// exact margin) and the capability P. Everything per step is fixed-size or max-size Eigen; the
// result buffers are sized once per stretch of steps.
#pragma once

#include "quadcap/bounded_lsq.hpp"
#include "quadcap/controller.hpp"
#include "quadcap/ekf.hpp"
#include "quadcap/facet_table.hpp"
#include "quadcap/random.hpp"
#include "quadcap/zonotope.hpp"

#include <array>
#include <chrono>
#include <cstdint>
#include <functional>
#include <limits>
#include <memory>
#include <random>
#include <string>
#include <vector>

namespace quadcap {

// Rotor health k_i(t) as a piecewise-linear function through knots (t_j, k_j), held before the
// first and after the last knot; a repeated time is a jump (the later knot wins at that time).
// No knots: healthy (k = 1). Step and ramp faults are written as knots by the caller.
struct HealthSchedule {
    std::vector<double> times;   // s, non-decreasing
    std::vector<double> health;  // in [0, 1]
    double at(double t) const;
};

// Rotor health from the estimated fault vector (docs/method.md §5.2, paper eq. 23):
// minimise ||B_f (I - K) f_c - d||^2 over k in [0, 1]^m.
// - Four rotors with invertible B_f: separable, 1 - k_i = (B_f^-1 d)_i / f_c,i.
// - Otherwise underdetermined: the residual is weighted by the inverse covariance of d,
//   W = P_dd(T,T) P_dd^-1 (thrust-equivalent units, N^2: a channel the filter knows better counts
//   more, and the thrust channel, whose estimate wanders with the altitude loop, less), and the
//   tie-breaker adds tie_break^2 ||k - k_prev||^2 (N^2), so among the (near-)minimisers the one
//   closest to the previous estimate wins, starting from healthy; a strictly convex bounded
//   least-squares problem of m unknowns (box_qp, warm-started from the last step's solution and
//   working set). Without a positive-definite P_dd, W = I.
// A rotor commanded below guard_fraction * f_max carries no information about its health: its
// estimate is held.
class RotorHealthEstimator {
public:
    RotorHealthEstimator() = default;
    RotorHealthEstimator(const Effectiveness& bf, const RotorVector& f_max, double guard_fraction,
                         double tie_break);
    void reset();
    const RotorVector& update(const Control& d, const RotorVector& f_c,
                              const Eigen::Matrix4d& p_dd);
    const RotorVector& estimate() const { return k_; }
    bool separable() const { return separable_; }
    // Standard deviation of k_hat from the covariance P_dd (4 x 4) of d, through the fit
    // linearised at its solution: with A = B_f diag(f_c) over the rotors the guard does not
    // hold, the fit is k = 1 - M d + (terms free of d), M = (A^T W A + tie_break^2 I)^-1 A^T W
    // (separable: M = diag(1/f_c) B_f^-1), so Cov(k) = M P_dd M^T and k_std = sqrt(diag).
    // The bounds [0, 1] are not part of the linearisation (the spread of the unclipped fit). A
    // held rotor carries no information: NaN.
    RotorVector standard_deviation(const Eigen::Matrix4d& p_dd, const RotorVector& f_c) const;

private:
    Effectiveness bf_;
    Eigen::Matrix4d bf_inverse_ = Eigen::Matrix4d::Identity();
    RotorVector guard_;
    RotorVector k_;
    double tie_break_ = 0.0;
    bool separable_ = false;
    BoundState bounds_{};
};

// The fitted surrogate rho_hat (paper eqs. 24-25). Functions of tau = prod k_i with coefficients:
// quadratic [a, b, c] (a t^2 + b t + c); double_exponential [a, b, c, d] (a e^(b t) + c e^(d t));
// fourier2 [a0, a1, b1, a2, b2, w] (a0 + a1 cos wt + b1 sin wt + a2 cos 2wt + b2 sin 2wt).
// multilinear is a function of k itself: interpolation of node values on grid^m (values in
// row-major order, rotor 1 slowest), extrapolated linearly from the edge cells outside the grid.
enum class FitFamily { quadratic, double_exponential, fourier2, multilinear };

struct RhoFit {
    FitFamily family = FitFamily::double_exponential;
    Eigen::Matrix<double, 6, 1> coefficients = Eigen::Matrix<double, 6, 1>::Zero();
    std::vector<double> grid;    // multilinear: node coordinates, increasing
    std::vector<double> values;  // multilinear: grid.size()^m node values
    double operator()(double tau) const;        // the tau families
    double at(const RotorVector& k) const;      // any family
    void validate(int rotors) const;
};

// The per-step estimation and assessment that the simulation loop (ScenarioRun) and the log
// replay (run_replay, replay.hpp) share: the fault EKF told the commanded virtual control
// u_c = B_f f_c, rotor health k_hat from its fault estimate (paper eq. 23), rho_hat (the fitted
// surrogate, eqs. 24-25, and the exact margin) at k_hat, and the capability P (eqs. 18, 26).
// The steps are separate calls so that a loop can time them; each is called once per step in
// the order filter, estimate_health, assess_margin, assess_capability.
class FaultAssessment {
public:
    FaultAssessment(const RigidBody& body, const Effectiveness& bf, const RotorVector& f_max,
                    const EkfTuning& tuning, double dt, double guard_fraction, double tie_break,
                    const RhoFit& fit, std::shared_ptr<const FacetTable> margin, double epsilon,
                    bool capability_from_exact);

    // x_hat = x0, d_hat = 0, P = P0, k_hat = 1.
    void reset(const State& x0);
    // EKF prior with the clipped command f_c held over the step, posterior from y; false when
    // the estimate is no longer finite.
    bool filter(const RotorVector& f_c, const Measurement& y);
    // The same with the fault walk's per-step covariance q_d instead of the tuning's.
    bool filter(const RotorVector& f_c, const Measurement& y, const Eigen::Matrix4d& q_d);
    // k_hat from d_hat and the command of the step just filtered.
    void estimate_health(const RotorVector& f_c);
    // k_hat from a given fault vector (a smoothed one) with its covariance, and command, as
    // estimate_health does.
    void estimate_health(const Control& d, const Eigen::Matrix4d& p_dd, const RotorVector& f_c);
    // The exact margin at k_hat from the facet table's certified candidate rows (NaN without a
    // table).
    void assess_margin();
    // The fitted rho_hat at k_hat and P = max(1 - ||x_hat - x_ref|| / (epsilon rho_hat), 0),
    // yaw error wrapped; 0 when rho_hat <= 0.
    void assess_capability(const State& x_ref);
    // The same at a given state estimate (a smoothed one) instead of the filter's.
    void assess_capability(const State& x_ref, const State& x_hat);

    const Augmented& estimate() const { return ekf_.estimate(); }
    const FaultEkf& filter_model() const { return ekf_; }
    const RotorVector& rotor_health() const { return health_.estimate(); }
    const RotorHealthEstimator& health_estimator() const { return health_; }
    double rho_fit() const { return rho_fit_; }
    double rho_exact() const { return rho_exact_; }
    double capability() const { return capability_; }
    // The exact-margin evaluator (its call and refill counts), or null without a table.
    const CertifiedMargin* margin() const { return margin_.get(); }

private:
    Effectiveness bf_;
    FaultEkf ekf_;
    RotorHealthEstimator health_;
    RhoFit fit_;
    std::unique_ptr<CertifiedMargin> margin_;
    double epsilon_ = 1.0;
    bool from_exact_ = true;
    double rho_fit_ = 0.0;
    double rho_exact_ = std::numeric_limits<double>::quiet_NaN();
    double capability_ = 0.0;
};

struct ScenarioSpec {
    RigidBody body;
    Eigen::MatrixXd B_f;  // 4 x m, rows [T, L, M, N]
    Eigen::VectorXd f_min, f_max;  // N, per rotor
    PdGains gains;
    HoverReference reference;
    ControllerType controller = ControllerType::pd;  // lqr: lqr_gain instead of gains
    LqrGain lqr_gain = LqrGain::Zero();
    double dt = 1e-3;       // s
    double duration = 1.0;  // s
    State initial_state = State::Zero();
    // Truth noise: process spectral density on p, q, r, v_h ((rad/s)^2/s, (m/s)^2/s), added as
    // per-step increments of variance q dt; measurement variance per sample (rad^2, m^2, ...).
    Eigen::Vector4d process_density = Eigen::Vector4d::Zero();
    Measurement measurement_variance = Measurement::Zero();
    EkfTuning ekf;  // per-step variances
    std::vector<HealthSchedule> faults;  // one per rotor
    double guard_fraction = 0.05;
    double tie_break = 0.01;  // N
    RhoFit fit;
    double epsilon = 1.0;
    bool capability_from_exact = true;
    double attitude_limit = 1.3962634015954636;  // rad (80 deg), |phi| or |theta| beyond: crash
    double ground = 0.0;                          // m, h below: crash
    // The exact margin rho(k) (docs/method.md §4.4), evaluated by a CertifiedMargin per series;
    // may be null:
    // rho_hat_exact and rho_true are then NaN.
    std::shared_ptr<const FacetTable> margin;

    int rotors() const { return static_cast<int>(B_f.cols()); }
    std::int64_t steps() const;
    void validate() const;  // std::invalid_argument naming the field
};

using Clock = std::chrono::steady_clock;
using Series = Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>;

// Mean wall time per step of each part of the loop, ns (filled when profiling is asked for).
struct StepProfile {
    double dynamics = 0;      // controller, allocation, damage, truth RK4 and noise
    double ekf = 0;           // predict and update
    double rotor_health = 0;  // k_hat
    double capability = 0;    // fit surrogate and P
    double margin = 0;        // exact margin at k_hat
    double margin_worst = 0;  // the slowest step's exact margin at k_hat
    double truth_margin = 0;  // exact margin at the true k (diagnostic, cached while k is fixed)
};

// The rows of a stretch of steps (one per step, the state at t_i and the command applied from
// t_i), and the run as it stands after them.
struct ScenarioResult {
    Eigen::VectorXd time;                    // s
    Series x, k, x_hat, d_hat, k_hat, f_c;   // truth, truth health, estimates, commands
    Eigen::VectorXd capability, rho_fit, rho_exact, rho_true;
    Series process_noise, measurement_noise;  // the noise these steps used, physical units
    double crash_time = std::numeric_limits<double>::quiet_NaN();
    std::string crash_reason;  // empty: no crash
    StepProfile profile;       // means over every step so far
    // Certified evaluations of rho at k_hat so far: calls and refills per candidate level
    // (level 0: passes over the whole table).
    std::int64_t margin_calls = 0;
    std::vector<std::int64_t> margin_refills;
};

// A scenario run that advances a stretch of steps at a time, so that a long run streams to its
// results file in pieces of bounded memory; one advance over every step is the whole run. The
// pieces of a run are identical to the rows of the whole run: the loop keeps all its state
// (truth, filter, rotor health, margin evaluators, noise generator) between calls.
// Noise is drawn step by step from a seeded generator unless both noise arrays are given
// (steps x 4 process increments, steps x 8 measurement errors, physical units; row i enters the
// step from t_i to t_i+1 and the measurement at t_i+1).
class ScenarioRun {
public:
    ScenarioRun(ScenarioSpec spec, std::uint64_t seed, const Series* process_noise = nullptr,
                const Series* measurement_noise = nullptr, bool profile = false);
    ScenarioRun(const ScenarioRun&) = delete;
    ScenarioRun& operator=(const ScenarioRun&) = delete;

    // The next up to `steps` steps (fewer at the end of the run or at a crash, none once done).
    ScenarioResult advance(std::int64_t steps);
    bool done() const { return done_; }
    std::int64_t steps_done() const { return next_; }
    std::int64_t steps() const { return steps_; }

private:
    void assess(Clock::time_point& clock);
    void stop(ScenarioResult& out, std::int64_t rows, double t, const char* reason);

    ScenarioSpec spec_;
    Effectiveness bf_;
    Allocator allocator_;
    FaultAssessment assessment_;
    std::unique_ptr<CertifiedMargin> truth_;  // the true k's exact margin, for the record
    Deviates<std::mt19937_64> noise_;
    bool noise_given_ = false;
    Series process_noise_, measurement_noise_;  // given noise (all steps)
    Eigen::Vector4d q_sd_;
    Measurement r_sd_;
    State x_ref_ = State::Zero();
    State x_;
    RotorVector k_cached_;
    double rho_true_ = std::numeric_limits<double>::quiet_NaN();
    std::int64_t steps_ = 0, next_ = 0;
    bool done_ = false, profile_ = false;
    StepProfile sums_;  // ns summed over the steps so far
    double crash_time_ = std::numeric_limits<double>::quiet_NaN();
    std::string crash_reason_;
};

}  // namespace quadcap
