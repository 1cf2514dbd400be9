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

std::int64_t ScenarioSpec::steps() const { return std::llround(duration / dt); }

void ScenarioSpec::validate() const {
    actuation.validate();
    controller.validate();
    const auto m = actuation.B_f.cols();
    if (static_cast<Eigen::Index>(faults.size()) != m)
        throw std::invalid_argument("faults: expected one schedule per rotor");
    for (const auto& s : faults)
        if (s.times.size() != s.health.size())
            throw std::invalid_argument("faults: times and health differ in length");
    if (!(dt > 0.0)) throw std::invalid_argument("dt: must be > 0");
    if (!(duration > 0.0)) throw std::invalid_argument("duration: must be > 0");
    if (!(duration / dt < 2e9)) throw std::invalid_argument("duration: more than 2e9 steps");
    if (steps() < 1) throw std::invalid_argument("duration: shorter than one step dt");
    assessment.validate(static_cast<int>(m));
}

ScenarioRun::ScenarioRun(ScenarioSpec spec, std::uint64_t seed, const Series* process_noise,
                         const Series* measurement_noise, bool profile)
    : spec_((spec.validate(), std::move(spec))),
      bf_(spec_.actuation.B_f),
      allocator_(bf_, spec_.actuation.f_min, spec_.actuation.f_max),
      assessment_(spec_.actuation, spec_.assessment, spec_.dt),
      truth_(spec_.assessment.margin
                 ? std::make_unique<CertifiedMargin>(spec_.assessment.margin)
                 : nullptr),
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
    x_ref_ = spec_.controller.hover_state();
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
        allocator_.allocate(
            spec_.controller.control(spec_.actuation.body, assessment_.estimate().head<8>()), f_c);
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
        x_ = rk4_step(spec_.actuation.body, x_, u, dt);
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
