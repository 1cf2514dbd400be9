#include "quadcap/replay.hpp"

#include "quadcap/cancel.hpp"

#include <Eigen/Eigenvalues>
#include <chrono>
#include <cmath>
#include <stdexcept>

namespace quadcap {

void ReplaySpec::validate() const {
    actuation.validate();
    if (!(dt > 0.0)) throw std::invalid_argument("dt: must be > 0");
    assessment.validate(rotors());
}

namespace {

constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();

// The reference of P at row i: the given set-point where finite, level flight along the
// estimate elsewhere (replay.hpp).
State reference_at(const Eigen::Ref<const Series>& reference, Eigen::Index i, const State& x_hat) {
    State x_ref = State::Zero();
    x_ref.segment<2>(2) = x_hat.segment<2>(2);  // psi_hat, h_hat
    x_ref(7) = x_hat(7);                        // v_h_hat
    if (reference.rows() == 0) return x_ref;
    for (int j = 0; j < 8; ++j)
        if (std::isfinite(reference(i, j))) x_ref(j) = reference(i, j);
    return x_ref;
}

// q_d = R_d^1/2 G diag(s) G^T R_d^1/2 with G = (B_f B_f^T)^-1/2 B_f (replay.hpp).
class RotorWalk {
public:
    RotorWalk(const Effectiveness& bf, const Eigen::Vector4d& fault) {
        Eigen::SelfAdjointEigenSolver<Eigen::Matrix4d> eig(bf * bf.transpose());
        const Eigen::Vector4d root = fault.cwiseSqrt();
        g_ = root.asDiagonal() * eig.operatorInverseSqrt() * bf;  // R_d^1/2 G
    }
    bool defined() const { return g_.allFinite(); }
    Eigen::Matrix4d operator()(const RotorVector& s) const {
        return g_ * s.asDiagonal() * g_.transpose();
    }

private:
    Effectiveness g_;
};

// Sizes the causal series to `rows` rows (m rotors), keeping the rows they hold: allocates
// them (uninitialised) at the start and cuts them where the filter failed.
void size_causal_series(ReplayResult& out, Eigen::Index rows, int m) {
    out.x_hat.conservativeResize(rows, 8);
    out.d_hat.conservativeResize(rows, 4);
    out.k_hat.conservativeResize(rows, m);
    out.k_std.conservativeResize(rows, m);
    out.capability.conservativeResize(rows);
    out.rho_fit.conservativeResize(rows);
    out.rho_exact.conservativeResize(rows);
    out.x_error.conservativeResize(rows, 8);
    out.innovation.conservativeResize(rows, 8);
    out.innovation_variance.conservativeResize(rows, 8);
}

}  // namespace

ReplayResult run_replay(const ReplaySpec& spec, const Eigen::Ref<const Series>& measured,
                        const Eigen::Ref<const Series>& thrust,
                        const Eigen::Ref<const Series>& reference,
                        const Eigen::Ref<const Series>& walk) {
    spec.validate();
    const Eigen::Index n = measured.rows();
    const int m = spec.rotors();
    if (measured.cols() != 8) throw std::invalid_argument("measured: expected N x 8 states");
    if (n < 1) throw std::invalid_argument("measured: expected at least one row");
    if (thrust.rows() != n || thrust.cols() != m)
        throw std::invalid_argument("thrust: expected " + std::to_string(n) + " x " +
                                    std::to_string(m) + " (rows of measured x rotors)");
    if (reference.rows() != 0 && (reference.rows() != n || reference.cols() != 8))
        throw std::invalid_argument("reference: expected " + std::to_string(n) +
                                    " x 8 (rows of measured x states) or none");
    if (walk.rows() != 0 && (walk.rows() != n || walk.cols() != m))
        throw std::invalid_argument("walk: expected " + std::to_string(n) + " x " +
                                    std::to_string(m) + " (rows of measured x rotors) or none");
    if (walk.rows() != 0 && !(walk.minCoeff() >= 0.0))
        throw std::invalid_argument("walk: factors must be >= 0");
    if (!measured.allFinite()) throw std::invalid_argument("measured: not finite");
    if (!thrust.allFinite()) throw std::invalid_argument("thrust: not finite");

    ReplayResult out;
    size_causal_series(out, n, m);
    // Filled as the filter goes (reserved, not value-initialised: zeroing 1.4 kB a step cost
    // a fifth of the smoothing).
    std::vector<FilterRecord> records;
    if (spec.smooth) reserve_records(records, static_cast<std::size_t>(n));

    const Effectiveness bf = spec.actuation.B_f;
    FaultAssessment assessment(spec.actuation, spec.assessment, spec.dt);
    assessment.reset(measured.row(0).transpose());
    const Eigen::Matrix4d tuned = assessment.filter_model().fault_walk();
    const RotorWalk rotor_walk(bf, spec.assessment.ekf.fault);
    if (walk.rows() != 0 && !rotor_walk.defined())
        throw std::invalid_argument("walk: needs B_f B_f^T invertible");
    auto assess = [&](Eigen::Index row) {
        assessment.assess_margin();
        assessment.assess_capability(
            reference_at(reference, row, assessment.estimate().head<8>()));
    };
    assess(0);

    RotorVector f_c(m);
    Eigen::Index rows = n;
    out.k_std.row(0).setConstant(kNaN);  // k_hat = 1 is the start, not a fit
    out.innovation.row(0).setConstant(kNaN);
    out.innovation_variance.row(0).setConstant(kNaN);
    for (Eigen::Index i = 0; i < n; ++i) {
        if ((i & 1023) == 0) cancel::check(i == 0 ? 0 : 1024);
        out.x_hat.row(i) = assessment.estimate().head<8>().transpose();
        out.d_hat.row(i) = assessment.estimate().tail<4>().transpose();
        out.k_hat.row(i) = assessment.rotor_health().transpose();
        out.capability(i) = assessment.capability();
        out.rho_fit(i) = assessment.rho_fit();
        out.rho_exact(i) = assessment.rho_exact();
        out.x_error.row(i) = assessment.state_error().transpose();
        if (i + 1 == n) break;
        f_c = thrust.row(i).transpose();
        const Eigen::Matrix4d q_d = walk.rows() ? rotor_walk(walk.row(i).transpose()) : tuned;
        Control drift = Control::Zero();
        if (spec.follow_commands && i > 0)
            drift.noalias() = bf * (RotorVector::Ones(m) - assessment.rotor_health())
                                       .cwiseProduct(f_c - thrust.row(i - 1).transpose());
        if (spec.smooth)
            records.push_back({assessment.estimate(), assessment.filter_model().covariance(),
                               bf * f_c, q_d, drift});
        if (!assessment.filter(f_c, measured.row(i + 1).transpose(), q_d, drift)) {
            out.failure_time = static_cast<double>(i + 1) * spec.dt;
            rows = i + 1;
            break;
        }
        const FaultEkf& ekf = assessment.filter_model();
        out.innovation.row(i + 1) = ekf.innovation().transpose();
        out.innovation_variance.row(i + 1) = ekf.innovation_variance().transpose();
        assessment.estimate_health(f_c);
        out.k_std.row(i + 1) = assessment.health_estimator()
                                   .standard_deviation(ekf.covariance().bottomRightCorner<4, 4>(), f_c)
                                   .transpose();
        assess(i + 1);
    }
    if (spec.smooth && rows == n)  // the last row's record (its command and walk are not used)
        records.push_back({assessment.estimate(), assessment.filter_model().covariance(),
                           Control::Zero(), Eigen::Matrix4d::Zero()});
    if (rows < n) size_causal_series(out, rows, m);

    const Eigen::Index smoothed_rows = spec.smooth ? rows : 0;
    out.x_smooth.resize(smoothed_rows, 8);
    out.d_smooth.resize(smoothed_rows, 4);
    out.k_smooth.resize(smoothed_rows, m);
    out.k_std_smooth.resize(smoothed_rows, m);
    out.capability_smooth.resize(smoothed_rows);
    out.rho_fit_smooth.resize(smoothed_rows);
    out.rho_exact_smooth.resize(smoothed_rows);
    out.x_error_smooth.resize(smoothed_rows, 8);
    if (!spec.smooth) return out;

    const auto start = std::chrono::steady_clock::now();
    const std::vector<SmoothedStep> smoothed_steps = smooth(assessment.filter_model(), records);
    out.smoothing_seconds =
        std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
    records = {};  // their memory, before the smoothed series are filled
    // The assessment at the smoothed estimate: a second FaultAssessment for its own k series
    // (the fit's warm start and tie-break follow the smoothed d) and margin evaluator.
    FaultAssessment smoothed(spec.actuation, spec.assessment, spec.dt);
    smoothed.reset(smoothed_steps[0].estimate.head<8>());
    for (Eigen::Index j = 0; j < rows; ++j) {
        if ((j & 1023) == 1023) cancel::check();
        const SmoothedStep& r = smoothed_steps[static_cast<std::size_t>(j)];
        f_c = thrust.row(j == 0 ? 0 : j - 1).transpose();
        const Control d = r.estimate.tail<4>();
        const State x = r.estimate.head<8>();
        smoothed.estimate_health(d, r.fault_covariance, f_c);
        smoothed.assess_margin();
        smoothed.assess_capability(reference_at(reference, j, x), x);
        out.x_smooth.row(j) = x.transpose();
        out.d_smooth.row(j) = d.transpose();
        out.k_smooth.row(j) = smoothed.rotor_health().transpose();
        out.k_std_smooth.row(j) = smoothed.health_estimator()
                                      .standard_deviation(r.fault_covariance, f_c)
                                      .transpose();
        out.capability_smooth(j) = smoothed.capability();
        out.rho_fit_smooth(j) = smoothed.rho_fit();
        out.rho_exact_smooth(j) = smoothed.rho_exact();
        out.x_error_smooth.row(j) = smoothed.state_error().transpose();
    }
    return out;
}

}  // namespace quadcap
