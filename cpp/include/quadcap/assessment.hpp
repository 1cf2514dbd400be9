// The real-time assessment a simulation and a log replay share (docs/method.md §5): the fault EKF
// told the commanded virtual control, rotor health k_hat from its fault estimate, rho_hat (the
// fitted surrogate and the exact margin) at k_hat, and the capability P; and the settings that
// define it. Everything per step is fixed-size or max-size Eigen.
#pragma once

#include "quadcap/actuation.hpp"
#include "quadcap/bounded_lsq.hpp"
#include "quadcap/ekf.hpp"
#include "quadcap/facet_table.hpp"

#include <limits>
#include <memory>
#include <vector>

namespace quadcap {

// Result rows of a run, one per step (row-major, as NumPy takes them).
using Series = Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>;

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

// The most rotors a multilinear surrogate takes: a step sums its cell's 2^m corners
// (Python: quadcap._core.MULTILINEAR_MAX_ROTORS, checked against the airframe where a run plans
// its surrogate, scenario.plan).
constexpr int kMultilinearMaxRotors = 12;

struct RhoFit {
    FitFamily family = FitFamily::double_exponential;
    Eigen::Matrix<double, 6, 1> coefficients = Eigen::Matrix<double, 6, 1>::Zero();
    std::vector<double> grid;    // multilinear: node coordinates, increasing
    std::vector<double> values;  // multilinear: grid.size()^m node values
    double operator()(double tau) const;        // the tau families
    double at(const RotorVector& k) const;      // any family
    void validate(int rotors) const;
};

// The assessment settings every run that assesses shares (the simulation loop, ScenarioSpec, and
// the log replay, ReplaySpec): the filter's tuning, the rotor-health fit, rho_hat's surrogate,
// epsilon, which rho_hat P is taken from, and the facet table of the exact margin.
struct AssessmentSettings {
    EkfTuning ekf;                // per-step variances at the run's filter step dt
    double guard_fraction = 0.05;  // of f_max: a rotor commanded below holds its k_hat
    double tie_break = 0.01;       // N (RotorHealthEstimator)
    RhoFit fit;                    // the fitted surrogate rho_hat
    double epsilon = 1.0;          // the controller coefficient, > 0
    bool capability_from_exact = true;  // P from the exact margin (else from the surrogate)
    // P's distance is ||e ./ state_scale|| (docs/method.md §5.4, §9.4): each state's unit per
    // unit of rho (rad, m, rad/s, m/s). Ones: the paper's raw-state norm, a simulation's; a
    // replay's from the healthy recovery region's reach along each state
    // (quadcap.specs.capability_scale). +inf leaves a state out of P.
    State state_scale = State::Ones();
    // The exact margin rho(k) (docs/method.md §4.4), evaluated by a CertifiedMargin per series;
    // may be null: rho_hat_exact (and a simulation's rho_true) are then NaN.
    std::shared_ptr<const FacetTable> margin;

    void validate(int rotors) const;  // std::invalid_argument naming the field
};

// The per-step estimation and assessment that the simulation loop (ScenarioRun) and the log
// replay (run_replay, replay.hpp) share: the fault EKF told the commanded virtual control
// u_c = B_f f_c, rotor health k_hat from its fault estimate (paper eq. 23), rho_hat (the fitted
// surrogate, eqs. 24-25, and the exact margin) at k_hat, and the capability P (eqs. 18, 26).
// The steps are separate calls so that a loop can time them; each is called once per step in
// the order filter, estimate_health, assess_margin, assess_capability.
class FaultAssessment {
public:
    // The filter steps dt (s), the step the settings' per-step variances are for.
    FaultAssessment(const Actuation& actuation, const AssessmentSettings& settings, double dt);

    // x_hat = x0, d_hat = 0, P = P0, k_hat = 1.
    void reset(const State& x0);
    // EKF prior with the clipped command f_c held over the step, posterior from y; false when
    // the estimate is no longer finite.
    bool filter(const RotorVector& f_c, const Measurement& y);
    // The same with the fault walk's per-step covariance q_d instead of the tuning's and a known
    // change of d at the start of the step (FaultEkf::predict).
    bool filter(const RotorVector& f_c, const Measurement& y, const Eigen::Matrix4d& q_d,
                const Control& drift);
    // k_hat from d_hat and the command of the step just filtered.
    void estimate_health(const RotorVector& f_c);
    // k_hat from a given fault vector (a smoothed one) with its covariance, and command, as
    // estimate_health does.
    void estimate_health(const Control& d, const Eigen::Matrix4d& p_dd, const RotorVector& f_c);
    // The exact margin at k_hat from the facet table's certified candidate rows (NaN without a
    // table).
    void assess_margin();
    // The fitted rho_hat at k_hat, the state error e = x_hat - x_ref (yaw wrapped) and
    // P = max(1 - ||e ./ s|| / (epsilon rho_hat), 0), s the settings' state_scale; 0 when
    // rho_hat <= 0.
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
    // e of the last assess_capability, in state units: e ./ s is what P measured against the
    // ball epsilon rho_hat.
    const State& state_error() const { return state_error_; }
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
    State inverse_scale_ = State::Ones();  // 1 ./ state_scale (0 for a state left out)
    double rho_fit_ = 0.0;
    double rho_exact_ = std::numeric_limits<double>::quiet_NaN();
    double capability_ = 0.0;
    State state_error_ = State::Zero();
};

}  // namespace quadcap
