#include "quadcap/assessment.hpp"

#include <algorithm>
#include <array>
#include <cmath>
#include <limits>
#include <stdexcept>
#include <string>

namespace quadcap {

RotorHealthEstimator::RotorHealthEstimator(const Effectiveness& bf, const RotorVector& f_max,
                                           double guard_fraction, double tie_break)
    : bf_(bf), guard_(guard_fraction * f_max), tie_break_(tie_break) {
    if (bf.cols() == 4) {
        const Eigen::Matrix4d square = bf;
        Eigen::JacobiSVD<Eigen::Matrix4d> svd(square);
        const auto sv = svd.singularValues();
        separable_ = sv(3) > 1e-9 * sv(0);
        if (separable_) bf_inverse_ = square.inverse();
    }
    reset();
}

void RotorHealthEstimator::reset() {
    k_ = RotorVector::Ones(bf_.cols());
    bounds_.fill(kAtLower);  // healthy: every e_i = 1 - k_i at its lower bound 0
}

namespace {

// W = P_dd(T,T) P_dd^-1 (RotorHealthEstimator), or I when P_dd is not positive definite.
Eigen::Matrix4d fit_weight(const Eigen::Matrix4d& p_dd) {
    Eigen::LLT<Eigen::Matrix4d> llt(p_dd);
    if (llt.info() != Eigen::Success || !(p_dd(0, 0) > 0.0)) return Eigen::Matrix4d::Identity();
    const Eigen::Matrix4d w = p_dd(0, 0) * llt.solve(Eigen::Matrix4d::Identity());
    return 0.5 * (w + w.transpose());
}

}  // namespace

const RotorVector& RotorHealthEstimator::update(const Control& d, const RotorVector& f_c,
                                                const Eigen::Matrix4d& p_dd) {
    const int m = static_cast<int>(bf_.cols());
    if (separable_) {
        const Eigen::Vector4d lost = bf_inverse_ * d;  // (I - K) f_c, N per rotor
        for (int i = 0; i < 4; ++i)
            if (f_c(i) > guard_(i)) k_(i) = std::clamp(1.0 - lost(i) / f_c(i), 0.0, 1.0);
        return k_;
    }
    // e = 1 - k: minimise (A e - d)^T W (A e - d) + w^2 ||e - e_prev||^2, A = B_f diag(f_c),
    // e in [0, 1], that is 1/2 e^T M e - r^T e with M = A^T W A + w^2 I (positive definite),
    // r = A^T W d + w^2 e_prev.
    const Effectiveness a = bf_ * f_c.asDiagonal();
    const Effectiveness wa = fit_weight(p_dd) * a;
    const RotorVector e_prev = RotorVector::Ones(m) - k_;
    SmallMatrix normal = a.transpose() * wa;
    normal.diagonal().array() += tie_break_ * tie_break_;
    const SmallVector rhs = wa.transpose() * d + tie_break_ * tie_break_ * e_prev;
    SmallVector lo = SmallVector::Zero(m), hi = SmallVector::Ones(m);
    for (int i = 0; i < m; ++i)
        if (!(f_c(i) > guard_(i))) lo(i) = hi(i) = e_prev(i);  // held: fixed at the last value
    const SmallVector e = box_qp(normal, rhs, lo, hi, e_prev, bounds_);
    k_ = (RotorVector::Ones(m) - e).cwiseMax(0.0).cwiseMin(1.0);
    return k_;
}

RotorVector RotorHealthEstimator::standard_deviation(const Eigen::Matrix4d& p_dd,
                                                    const RotorVector& f_c) const {
    constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();
    const int m = static_cast<int>(bf_.cols());
    RotorVector k_std = RotorVector::Constant(m, kNaN);
    if (separable_) {
        for (int i = 0; i < 4; ++i) {
            if (!(f_c(i) > guard_(i))) continue;
            const Eigen::RowVector4d row = bf_inverse_.row(i) / f_c(i);  // row i of M
            k_std(i) = std::sqrt(row * p_dd * row.transpose());
        }
        return k_std;
    }
    using Free = Eigen::Matrix<double, 4, Eigen::Dynamic, 0, 4, kMaxRotors>;
    using Normal = Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, 0, kMaxRotors,
                                 kMaxRotors>;
    std::array<int, kMaxRotors> free{};
    int nf = 0;
    for (int i = 0; i < m; ++i)
        if (f_c(i) > guard_(i)) free[nf++] = i;
    if (nf == 0) return k_std;
    Free a(4, nf);
    for (int j = 0; j < nf; ++j) a.col(j) = bf_.col(free[j]) * f_c(free[j]);
    const Free wa = fit_weight(p_dd) * a;
    Normal normal = a.transpose() * wa;
    normal.diagonal().array() += tie_break_ * tie_break_;
    const Eigen::Matrix<double, Eigen::Dynamic, 4, 0, kMaxRotors, 4> gain =
        normal.ldlt().solve(wa.transpose());  // M, nf x 4
    for (int j = 0; j < nf; ++j)
        k_std(free[j]) = std::sqrt(gain.row(j) * p_dd * gain.row(j).transpose());
    return k_std;
}

double RhoFit::operator()(double tau) const {
    const auto& c = coefficients;
    switch (family) {
        case FitFamily::quadratic:
            return (c(0) * tau + c(1)) * tau + c(2);
        case FitFamily::double_exponential:
            return c(0) * std::exp(c(1) * tau) + c(2) * std::exp(c(3) * tau);
        case FitFamily::fourier2: {
            const double wt = c(5) * tau;
            return c(0) + c(1) * std::cos(wt) + c(2) * std::sin(wt) + c(3) * std::cos(2 * wt) +
                   c(4) * std::sin(2 * wt);
        }
        case FitFamily::multilinear:
            break;
    }
    return std::numeric_limits<double>::quiet_NaN();
}

double RhoFit::at(const RotorVector& k) const {
    if (family != FitFamily::multilinear) return (*this)(k.prod());
    const int m = static_cast<int>(k.size());
    const int levels = static_cast<int>(grid.size());
    std::array<int, kMaxRotors> cell{};
    std::array<double, kMaxRotors> weight{};
    std::array<std::size_t, kMaxRotors> stride{};
    std::size_t s = 1;
    for (int r = m - 1; r >= 0; --r) {
        stride[r] = s;
        s *= static_cast<std::size_t>(levels);
    }
    for (int r = 0; r < m; ++r) {
        // The cell holding k_r (the edge cell outside the grid: linear extrapolation).
        const auto it = std::upper_bound(grid.begin(), grid.end(), k(r));
        const int j = std::clamp(static_cast<int>(it - grid.begin()) - 1, 0, levels - 2);
        cell[r] = j;
        weight[r] = (k(r) - grid[j]) / (grid[j + 1] - grid[j]);
    }
    double sum = 0.0;
    for (std::uint32_t corner = 0; corner < (1u << m); ++corner) {
        double w = 1.0;
        std::size_t index = 0;
        for (int r = 0; r < m; ++r) {
            const bool upper = (corner >> r) & 1u;
            w *= upper ? weight[r] : 1.0 - weight[r];
            index += (cell[r] + (upper ? 1 : 0)) * stride[r];
        }
        sum += w * values[index];
    }
    return sum;
}

void RhoFit::validate(int rotors) const {
    if (family != FitFamily::multilinear) return;
    if (grid.size() < 2) throw std::invalid_argument("fit: multilinear grid needs 2 or more nodes");
    for (std::size_t i = 1; i < grid.size(); ++i)
        if (!(grid[i] > grid[i - 1]))
            throw std::invalid_argument("fit: multilinear grid must increase");
    if (rotors > kMultilinearMaxRotors)
        throw std::invalid_argument("fit: multilinear needs at most " +
                                    std::to_string(kMultilinearMaxRotors) + " rotors");
    double count = std::pow(static_cast<double>(grid.size()), rotors);
    if (static_cast<double>(values.size()) != count)
        throw std::invalid_argument("fit: multilinear needs grid size ^ rotors node values");
}

void AssessmentSettings::validate(int rotors) const {
    if (!(epsilon > 0.0)) throw std::invalid_argument("epsilon: must be > 0");
    if (!(state_scale.array() > 0.0).all())
        throw std::invalid_argument("state_scale: must be > 0 (+inf leaves a state out)");
    fit.validate(rotors);
    if (capability_from_exact && !margin)
        throw std::invalid_argument("margin: P from the exact margin needs a facet table");
}

FaultAssessment::FaultAssessment(const Actuation& actuation, const AssessmentSettings& settings,
                                 double dt)
    : bf_(actuation.B_f),
      ekf_(actuation.body, settings.ekf, dt),
      health_(bf_, actuation.f_max, settings.guard_fraction, settings.tie_break),
      fit_(settings.fit),
      margin_(settings.margin ? std::make_unique<CertifiedMargin>(settings.margin) : nullptr),
      epsilon_(settings.epsilon),
      from_exact_(settings.capability_from_exact),
      inverse_scale_(settings.state_scale.cwiseInverse()) {}

void FaultAssessment::reset(const State& x0) {
    ekf_.reset(x0);
    health_.reset();
}

bool FaultAssessment::filter(const RotorVector& f_c, const Measurement& y) {
    return filter(f_c, y, ekf_.fault_walk(), Control::Zero());
}

bool FaultAssessment::filter(const RotorVector& f_c, const Measurement& y,
                             const Eigen::Matrix4d& q_d, const Control& drift) {
    const Control u_c = bf_ * f_c;
    ekf_.predict(u_c, q_d, drift);
    ekf_.update(y);
    return ekf_.estimate().allFinite();
}

void FaultAssessment::estimate_health(const RotorVector& f_c) {
    health_.update(ekf_.estimate().tail<4>(), f_c, ekf_.covariance().bottomRightCorner<4, 4>());
}

void FaultAssessment::estimate_health(const Control& d, const Eigen::Matrix4d& p_dd,
                                      const RotorVector& f_c) {
    health_.update(d, f_c, p_dd);
}

void FaultAssessment::assess_margin() {
    if (margin_) rho_exact_ = (*margin_)(health_.estimate());
}

void FaultAssessment::assess_capability(const State& x_ref) {
    assess_capability(x_ref, ekf_.estimate().head<8>());
}

void FaultAssessment::assess_capability(const State& x_ref, const State& x_hat) {
    rho_fit_ = fit_.at(health_.estimate());
    state_error_ = x_hat - x_ref;
    state_error_(2) = wrap_angle(state_error_(2));
    const double rho = from_exact_ ? rho_exact_ : rho_fit_;
    const double radius = epsilon_ * rho;
    // Eqs. 18, 26 in the scaled norm; with s = 1 (a simulation) the product is e itself.
    const double distance = state_error_.cwiseProduct(inverse_scale_).norm();
    capability_ = radius > 0.0 ? std::max(1.0 - distance / radius, 0.0) : 0.0;
}

}  // namespace quadcap
