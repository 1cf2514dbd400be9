// Replay of a recorded flight: the assessment of the simulation loop (the fault EKF, rotor
// health k_hat, rho_hat and P; FaultAssessment in scenario.hpp) driven by measured states and
// logged rotor thrust commands on one uniform clock instead of a simulated truth; then, as the
// whole log is at hand, the same assessment at the fixed-interval smoothed estimate
// (smoother.hpp).
#pragma once

#include "quadcap/actuation.hpp"
#include "quadcap/assessment.hpp"
#include "quadcap/smoother.hpp"

#include <limits>
#include <string>

namespace quadcap {

struct ReplaySpec {
    Actuation actuation;            // f_max sets the rotor-health guard
    double dt = 0.02;               // s, the log clock's period (the EKF's step)
    AssessmentSettings assessment;  // its tuning per step of dt
    bool smooth = true;  // false: no backward pass (the smoothed series are then empty)
    // d follows the commands at the estimated health (run_replay); false: d is the paper's
    // random walk alone.
    bool follow_commands = true;

    int rotors() const { return actuation.rotors(); }
    void validate() const;  // std::invalid_argument naming the field
};

struct ReplayResult {
    // The causal filter, one row per clock tick: the estimate at t_i from the rows up to t_i.
    Series x_hat, d_hat, k_hat;
    Series k_std;  // standard deviation of k_hat (RotorHealthEstimator); NaN: held or row 0
    Eigen::VectorXd capability, rho_fit, rho_exact;
    Series x_error;  // x_hat - x_ref of P, yaw wrapped (FaultAssessment::state_error)
    // Of the update at t_i: measured y_i - x_i|i-1, and P_i|i-1 + R on the diagonal (row 0 NaN).
    Series innovation, innovation_variance;
    // The smoothed estimate at t_i from every row, and k, k_std, P, rho_hat there (the rows of
    // the causal series; 0 rows when the spec asks for no smoothing).
    Series x_smooth, d_smooth, k_smooth, k_std_smooth;
    Eigen::VectorXd capability_smooth, rho_fit_smooth, rho_exact_smooth;
    Series x_error_smooth;
    // The EKF's estimate stopped being finite at this tick (the rows end there); NaN otherwise.
    double failure_time = std::numeric_limits<double>::quiet_NaN();
    // Wall time of the backward pass alone (s; 0 without smoothing): what the benchmarks set
    // against its NumPy port.
    double smoothing_seconds = 0.0;
};

// measured: N x 8 states (phi, theta, psi unwrapped, h, p, q, r, v_h) at t_i = i dt; thrust:
// N x m rotor thrust commands (N) applied from t_i to t_i+1. The filter starts at the first
// measurement with d_hat = 0 and k_hat = 1; step i predicts with thrust row i and updates with
// measured row i+1, as the simulation loop does, and k_hat at t_i+1 is fitted with thrust row i.
// The smoothed k at t_i is fitted in time order with the same command (row 0: thrust row 0).
// reference: N x 8 set-points in the state order, or 0 rows. P is taken against it where it is
// finite, and elsewhere (a NaN entry, or no reference) against level flight along the estimated
// vertical path and heading, x_ref = [0, 0, psi_hat, h_hat, 0, 0, 0, v_h_hat]: the margin to
// bring the attitude and body rates back to level, so that a climb or descent the autopilot
// asked for is not counted as an error (a height loss shows in k_hat and rho_hat). The same
// reference serves the causal and the smoothed P, each with its own estimate in the fallback.
// walk: N x m factors on each rotor's share of the fault walk over step i (t_i to t_i+1), or 0
// rows (all 1): a walk that moves only along the rotors whose health is expected to change
// (docs/method.md §9.5). With G = (B_f B_f^T)^-1/2 B_f (so G G^T = I) and s the row's factors,
// the step's walk covariance is R_d^1/2 G diag(s) G^T R_d^1/2, which is diag(R_d) for s = 1;
// for the packaged R_d rule (a thrust walk q per rotor through diag(B_f B_f^T)) and a
// symmetric airframe, rotor j alone walks along its own column: q b_j b_j^T.
// With spec.follow_commands, a rotor's health, not its lost thrust, is what persists from one
// step to the next: when the commands change at t_i (i >= 1), d moves by the change at the
// estimated health, B_f diag(1 - k_hat_i) (f_c,i - f_c,i-1), before the walk (a known input of
// the prior, which the smoother's priors repeat; docs/method.md §9.5).
ReplayResult run_replay(const ReplaySpec& spec, const Eigen::Ref<const Series>& measured,
                        const Eigen::Ref<const Series>& thrust,
                        const Eigen::Ref<const Series>& reference = Series(0, 8),
                        const Eigen::Ref<const Series>& walk = Series(0, 0));

}  // namespace quadcap
