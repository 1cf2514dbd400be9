#include "quadcap/scenario.hpp"

#include "quadcap/cancel.hpp"

#include <algorithm>
#include <array>
#include <chrono>
#include <cmath>
#include <limits>
#include <stdexcept>

namespace quadcap {

namespace {

double elapsed_ns(Clock::time_point& since) {
    const auto now = Clock::now();
    const double ns = std::chrono::duration<double, std::nano>(now - since).count();
    since = now;
    return ns;
}

}  // namespace

double HealthSchedule::at(double t) const {
    const std::size_t n = times.size();
    if (n == 0) return 1.0;
    if (t < times[0]) return health[0];
    std::size_t j = 0;  // the last knot with times[j] <= t
    while (j + 1 < n && times[j + 1] <= t) ++j;
    if (j + 1 == n) return health[j];
    const double w = (t - times[j]) / (times[j + 1] - times[j]);
    return health[j] + w * (health[j + 1] - health[j]);
}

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
    using Free = Eigen::Matrix<double, 4, Eigen::Dynamic, 0, 4, kLoopMaxRotors>;
    using Normal = Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, 0, kLoopMaxRotors,
                                 kLoopMaxRotors>;
    std::array<int, kLoopMaxRotors> free{};
    int nf = 0;
    for (int i = 0; i < m; ++i)
        if (f_c(i) > guard_(i)) free[nf++] = i;
    if (nf == 0) return k_std;
    Free a(4, nf);
    for (int j = 0; j < nf; ++j) a.col(j) = bf_.col(free[j]) * f_c(free[j]);
    const Free wa = fit_weight(p_dd) * a;
    Normal normal = a.transpose() * wa;
    normal.diagonal().array() += tie_break_ * tie_break_;
    const Eigen::Matrix<double, Eigen::Dynamic, 4, 0, kLoopMaxRotors, 4> gain =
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
    std::array<int, kLoopMaxRotors> cell{};
    std::array<double, kLoopMaxRotors> weight{};
    std::array<std::size_t, kLoopMaxRotors> stride{};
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
    if (rotors > 12) throw std::invalid_argument("fit: multilinear needs at most 12 rotors");
    double count = std::pow(static_cast<double>(grid.size()), rotors);
    if (static_cast<double>(values.size()) != count)
        throw std::invalid_argument("fit: multilinear needs grid size ^ rotors node values");
}

FaultAssessment::FaultAssessment(const RigidBody& body, const Effectiveness& bf,
                                 const RotorVector& f_max, const EkfTuning& tuning, double dt,
                                 double guard_fraction, double tie_break, const RhoFit& fit,
                                 std::shared_ptr<const FacetTable> margin, double epsilon,
                                 bool capability_from_exact)
    : bf_(bf),
      ekf_(body, tuning, dt),
      health_(bf, f_max, guard_fraction, tie_break),
      fit_(fit),
      margin_(margin ? std::make_unique<CertifiedMargin>(std::move(margin)) : nullptr),
      epsilon_(epsilon),
      from_exact_(capability_from_exact) {}

void FaultAssessment::reset(const State& x0) {
    ekf_.reset(x0);
    health_.reset();
}

bool FaultAssessment::filter(const RotorVector& f_c, const Measurement& y) {
    return filter(f_c, y, ekf_.fault_walk());
}

bool FaultAssessment::filter(const RotorVector& f_c, const Measurement& y,
                             const Eigen::Matrix4d& q_d) {
    const Control u_c = bf_ * f_c;
    ekf_.predict(u_c, q_d);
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
    State error = x_hat - x_ref;
    error(2) = wrap_angle(error(2));
    const double rho = from_exact_ ? rho_exact_ : rho_fit_;
    const double radius = epsilon_ * rho;
    capability_ = radius > 0.0 ? std::max(1.0 - error.norm() / radius, 0.0) : 0.0;
}

std::int64_t ScenarioSpec::steps() const { return std::llround(duration / dt); }

void ScenarioSpec::validate() const {
    check_actuation(B_f, f_min, f_max);
    const auto m = B_f.cols();
    if (static_cast<Eigen::Index>(faults.size()) != m)
        throw std::invalid_argument("faults: expected one schedule per rotor");
    for (const auto& s : faults)
        if (s.times.size() != s.health.size())
            throw std::invalid_argument("faults: times and health differ in length");
    if (!(dt > 0.0)) throw std::invalid_argument("dt: must be > 0");
    if (!(duration > 0.0)) throw std::invalid_argument("duration: must be > 0");
    if (!(duration / dt < 2e9)) throw std::invalid_argument("duration: more than 2e9 steps");
    if (steps() < 1) throw std::invalid_argument("duration: shorter than one step dt");
    if (!(epsilon > 0.0)) throw std::invalid_argument("epsilon: must be > 0");
    if (!(body.mass > 0.0) || !(body.inertia.minCoeff() > 0.0))
        throw std::invalid_argument("body: mass and inertia must be > 0");
    fit.validate(static_cast<int>(m));
    if (capability_from_exact && !margin)
        throw std::invalid_argument("margin: P from the exact margin needs a facet table");
}

ScenarioRun::ScenarioRun(ScenarioSpec spec, std::uint64_t seed, const Series* process_noise,
                         const Series* measurement_noise, bool profile)
    : spec_((spec.validate(), std::move(spec))),
      bf_(spec_.B_f),
      allocator_(bf_, spec_.f_min, spec_.f_max),
      assessment_(spec_.body, bf_, spec_.f_max, spec_.ekf, spec_.dt, spec_.guard_fraction,
                  spec_.tie_break, spec_.fit, spec_.margin, spec_.epsilon,
                  spec_.capability_from_exact),
      truth_(spec_.margin ? std::make_unique<CertifiedMargin>(spec_.margin) : nullptr),
      noise_(std::mt19937_64(seed)),
      q_sd_((spec_.process_density * spec_.dt).cwiseSqrt()),
      r_sd_(spec_.measurement_variance.cwiseSqrt()),
      x_(spec_.initial_state),
      k_cached_(RotorVector::Constant(spec_.rotors(), std::numeric_limits<double>::quiet_NaN())),
      steps_(spec_.steps()),
      profile_(profile) {
    if ((process_noise == nullptr) != (measurement_noise == nullptr))
        throw std::invalid_argument("noise: give both process and measurement noise, or neither");
    if (process_noise != nullptr) {
        if (process_noise->rows() != steps_ || process_noise->cols() != 4)
            throw std::invalid_argument("process_noise: expected " + std::to_string(steps_) +
                                        " x 4 (steps x [p, q, r, v_h])");
        if (measurement_noise->rows() != steps_ || measurement_noise->cols() != 8)
            throw std::invalid_argument("measurement_noise: expected " + std::to_string(steps_) +
                                        " x 8 (steps x states)");
        noise_given_ = true;
        process_noise_ = *process_noise;
        measurement_noise_ = *measurement_noise;
    }
    assessment_.reset(spec_.initial_state);
    x_ref_(2) = spec_.reference.psi;
    x_ref_(3) = spec_.reference.h;
    auto clock = Clock::now();
    assess(clock);
}

void ScenarioRun::assess(Clock::time_point& clock) {
    assessment_.assess_margin();
    if (profile_) {
        const double ns = elapsed_ns(clock);
        sums_.margin += ns;
        sums_.margin_worst = std::max(sums_.margin_worst, ns);
    }
    assessment_.assess_capability(x_ref_);
    if (profile_) sums_.capability += elapsed_ns(clock);
}

void ScenarioRun::stop(ScenarioResult& out, std::int64_t rows, double t, const char* reason) {
    crash_time_ = t;
    crash_reason_ = reason;
    done_ = true;
    out.time.conservativeResize(rows);
    for (Series* s : {&out.x, &out.k, &out.x_hat, &out.d_hat, &out.k_hat, &out.f_c,
                      &out.process_noise, &out.measurement_noise})
        s->conservativeResize(rows, Eigen::NoChange);
    for (Eigen::VectorXd* v : {&out.capability, &out.rho_fit, &out.rho_exact, &out.rho_true})
        v->conservativeResize(rows);
}

ScenarioResult ScenarioRun::advance(std::int64_t steps) {
    if (steps < 0) throw std::invalid_argument("steps: must be >= 0");
    const std::int64_t first = next_;
    const std::int64_t n = done_ ? 0 : std::min(steps, steps_ - first);
    const int m = spec_.rotors();
    const double dt = spec_.dt;

    ScenarioResult out;
    out.time.resize(n);
    out.x.resize(n, 8);
    out.k.resize(n, m);
    out.x_hat.resize(n, 8);
    out.d_hat.resize(n, 4);
    out.k_hat.resize(n, m);
    out.f_c.resize(n, m);
    out.capability.resize(n);
    out.rho_fit.resize(n);
    out.rho_exact.resize(n);
    out.rho_true.resize(n);
    out.process_noise.resize(n, 4);
    out.measurement_noise.resize(n, 8);

    RotorVector k_true(m), f_c(m);
    Clock::time_point clock;
    std::int64_t reported = first;
    for (std::int64_t r = 0; r < n; ++r) {
        const std::int64_t i = first + r;
        if ((r & 1023) == 0) {  // about every millisecond
            cancel::check(i - reported);
            reported = i;
        }
        const double t = static_cast<double>(i) * dt;
        if (profile_) clock = Clock::now();
        for (int j = 0; j < m; ++j) k_true(j) = spec_.faults[j].at(t);
        // The controller sees the estimate; the EKF is told the clipped command B_f f_c.
        allocator_.allocate(hover_control(spec_.body, spec_.controller, spec_.gains,
                                          spec_.lqr_gain, spec_.reference,
                                          assessment_.estimate().head<8>()),
                            f_c);
        const Control u = bf_ * k_true.cwiseProduct(f_c);  // delivered: rotor i gives k_i f_c,i
        if (profile_) sums_.dynamics += elapsed_ns(clock);
        if (truth_ && k_true != k_cached_) {
            rho_true_ = (*truth_)(k_true);
            k_cached_ = k_true;
        }
        if (profile_) sums_.truth_margin += elapsed_ns(clock);

        if (noise_given_) {
            out.process_noise.row(r) = process_noise_.row(i);
            out.measurement_noise.row(r) = measurement_noise_.row(i);
        } else {  // per step, in the order process then measurement
            for (int j = 0; j < 4; ++j) out.process_noise(r, j) = q_sd_(j) * noise_.normal();
            for (int j = 0; j < 8; ++j) out.measurement_noise(r, j) = r_sd_(j) * noise_.normal();
        }
        out.time(r) = t;
        out.x.row(r) = x_.transpose();
        out.k.row(r) = k_true.transpose();
        out.x_hat.row(r) = assessment_.estimate().head<8>().transpose();
        out.d_hat.row(r) = assessment_.estimate().tail<4>().transpose();
        out.k_hat.row(r) = assessment_.rotor_health().transpose();
        out.f_c.row(r) = f_c.transpose();
        out.capability(r) = assessment_.capability();
        out.rho_fit(r) = assessment_.rho_fit();
        out.rho_exact(r) = assessment_.rho_exact();
        out.rho_true(r) = rho_true_;
        if (profile_) clock = Clock::now();

        next_ = i + 1;
        x_ = rk4_step(spec_.body, x_, u, dt);
        x_.tail<4>() += out.process_noise.row(r).transpose();
        const double t_next = static_cast<double>(i + 1) * dt;
        const char* crash = nullptr;
        if (!x_.allFinite())
            crash = "non-finite state";
        else if (std::abs(x_(0)) > spec_.attitude_limit || std::abs(x_(1)) > spec_.attitude_limit)
            crash = "attitude beyond limit";
        else if (x_(3) < spec_.ground)
            crash = "ground";
        if (crash != nullptr) {
            stop(out, r + 1, t_next, crash);
            break;
        }
        const Measurement y = x_ + out.measurement_noise.row(r).transpose();
        if (profile_) sums_.dynamics += elapsed_ns(clock);

        const bool finite = assessment_.filter(f_c, y);
        if (profile_) sums_.ekf += elapsed_ns(clock);
        if (!finite) {
            stop(out, r + 1, t_next, "non-finite estimate");
            break;
        }
        assessment_.estimate_health(f_c);
        if (profile_) sums_.rotor_health += elapsed_ns(clock);
        assess(clock);
    }
    cancel::advance(next_ - reported);
    if (next_ == steps_) done_ = true;

    out.crash_time = crash_time_;
    out.crash_reason = crash_reason_;
    if (const CertifiedMargin* exact = assessment_.margin()) {
        out.margin_calls = exact->calls();
        out.margin_refills = exact->refills();
    }
    if (profile_ && next_ > 0) {
        out.profile = sums_;
        auto& p = out.profile;
        for (double* v : {&p.dynamics, &p.ekf, &p.rotor_health, &p.capability, &p.margin,
                          &p.truth_margin})
            *v /= static_cast<double>(next_);
    }
    return out;
}

}  // namespace quadcap
