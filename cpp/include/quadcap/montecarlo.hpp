// Controller coefficient epsilon (docs/method.md §6.2; paper section 3.4, eq. 28): Monte-Carlo
// trials of the
// noise-free nonlinear closed loop of the healthy airframe from random initial errors.
//
// Each trial's random numbers come from a stream keyed by (seed, trial index) only, so a batch
// gives bit-identical results however it is split into chunks and threads (or machines).
#pragma once

#include "quadcap/actuation.hpp"
#include "quadcap/controller.hpp"
#include "quadcap/random.hpp"

#include <cstdint>

namespace quadcap {

// A trial's random stream: keyed by (seed, trial index) only.
using TrialRandom = Deviates<SplitMix64>;

// The paper's initial error e0 = x0 - x_ref of a trial: norm uniform in [0, radius] and a
// direction uniform on the unit sphere of R^8 (normalised Gaussian), in raw state units
// (rad, m, rad/s, m/s) as the paper takes the norm.
State initial_error(std::uint64_t seed, std::uint64_t trial, double radius);

struct EpsilonSpec {
    Actuation actuation;        // the healthy airframe
    ControllerSpec controller;  // it sees the true state
    double dt = 1e-3;       // s
    double horizon = 0.8;   // s, closed-loop time per trial
    double radius = 1.0;    // rho: initial errors have norm in [0, radius]
    double tolerance = 0.1; // success iff ||e(horizon)|| <= tolerance (same units as radius)
    double attitude_limit = 1.3962634015954636;  // rad (80 deg); beyond it the trial fails

    int rotors() const { return actuation.rotors(); }
    int steps() const;
    void validate() const;  // std::invalid_argument naming the field
};

// One trial from initial error e0: the truth follows x' = f(x, B_f f_c) (RK4, zero-order hold)
// with f_c the clipped allocation of the controller's u_c, the controller seeing the true state.
struct TrialOutcome {
    State final_error;     // e at the horizon (yaw wrapped), or at the step that crashed
    bool crashed = false;  // attitude beyond the limit or a non-finite state
};
TrialOutcome run_trial(const EpsilonSpec& spec, const State& e0);

using TrialStates = Eigen::Matrix<double, Eigen::Dynamic, 8, Eigen::RowMajor>;
using Flags = Eigen::Matrix<bool, Eigen::Dynamic, 1>;

struct TrialBatch {
    std::uint64_t first = 0;           // index of the first trial
    TrialStates initial_error;         // count x 8
    TrialStates final_error;           // count x 8
    Eigen::VectorXd final_error_norm;  // count
    Flags success, crashed;            // count
    std::int64_t successes() const { return success.count(); }
};

// Trials first .. first + count - 1 on `threads` std::threads (<= 0: every core).
TrialBatch run_trials(const EpsilonSpec& spec, std::uint64_t seed, std::uint64_t first,
                      std::int64_t count, int threads = 0);

}  // namespace quadcap
