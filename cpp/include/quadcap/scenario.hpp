// The 1 kHz real-time assessment loop (docs/method.md §5, 7): truth dynamics with rotor damage
// and noise, PD control and allocation, the fault EKF, rotor health k_hat, rho_hat (fitted surrogate and
// exact margin) and the capability P. Everything per step is fixed-size or max-size Eigen; the
// result buffers are sized once per stretch of steps.
#pragma once

#include "quadcap/actuation.hpp"
#include "quadcap/assessment.hpp"
#include "quadcap/controller.hpp"
#include "quadcap/random.hpp"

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

struct ScenarioSpec {
    Actuation actuation;
    ControllerSpec controller;  // it sees the estimate
    double dt = 1e-3;       // s
    double duration = 1.0;  // s
    State initial_state = State::Zero();
    // Truth noise: process spectral density on p, q, r, v_h ((rad/s)^2/s, (m/s)^2/s), added as
    // per-step increments of variance q dt; measurement variance per sample (rad^2, m^2, ...).
    Eigen::Vector4d process_density = Eigen::Vector4d::Zero();
    Measurement measurement_variance = Measurement::Zero();
    AssessmentSettings assessment;  // its tuning per step of dt
    std::vector<HealthSchedule> faults;  // one per rotor
    double attitude_limit = 1.3962634015954636;  // rad (80 deg), |phi| or |theta| beyond: crash
    double ground = 0.0;                          // m, h below: crash

    int rotors() const { return actuation.rotors(); }
    std::int64_t steps() const;
    void validate() const;  // std::invalid_argument naming the field
};

using Clock = std::chrono::steady_clock;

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
