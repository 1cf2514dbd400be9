#include "quadcap/montecarlo.hpp"

#include "quadcap/cancel.hpp"

#include <algorithm>
#include <atomic>
#include <cmath>
#include <stdexcept>
#include <thread>
#include <vector>

namespace quadcap {

namespace {

// The closed loop of one airframe and controller, set up once per batch and shared read-only by
// the threads (every per-step object is fixed- or max-size: no allocation in the loop).
class ClosedLoop {
public:
    explicit ClosedLoop(const EpsilonSpec& spec)
        : spec_(spec),
          bf_(spec.actuation.B_f),
          allocator_(bf_, RotorVector(spec.actuation.f_min), RotorVector(spec.actuation.f_max)),
          steps_(spec.steps()),
          x_ref_(spec.controller.hover_state()) {}

    TrialOutcome run(const State& e0) const {
        const EpsilonSpec& s = spec_;
        const RigidBody& body = s.actuation.body;
        State x = x_ref_ + e0;
        RotorVector f(bf_.cols());
        TrialOutcome out;
        for (int i = 0; i < steps_; ++i) {
            allocator_.allocate(s.controller.control(body, x), f);
            const Control u = bf_ * f;
            x = rk4_step(body, x, u, s.dt);
            if (!x.allFinite() || std::abs(x(0)) > s.attitude_limit ||
                std::abs(x(1)) > s.attitude_limit) {
                out.crashed = true;
                break;
            }
        }
        out.final_error = x - x_ref_;
        out.final_error(2) = wrap_angle(out.final_error(2));
        return out;
    }

private:
    const EpsilonSpec& spec_;
    Effectiveness bf_;
    Allocator allocator_;
    int steps_;
    State x_ref_;
};

}  // namespace

State initial_error(std::uint64_t seed, std::uint64_t trial, double radius) {
    TrialRandom random(SplitMix64(seed, trial));
    State direction;
    for (int j = 0; j < 8; ++j) direction(j) = random.normal();
    const double norm = radius * random.uniform();  // drawn after the direction
    return direction * (norm / direction.norm());
}

int EpsilonSpec::steps() const { return static_cast<int>(std::llround(horizon / dt)); }

void EpsilonSpec::validate() const {
    actuation.validate();
    controller.validate();
    if (!(dt > 0.0)) throw std::invalid_argument("dt: must be > 0");
    if (!(horizon > 0.0)) throw std::invalid_argument("horizon: must be > 0");
    if (!(horizon / dt < 2e9)) throw std::invalid_argument("horizon: more than 2e9 steps");
    if (steps() < 1) throw std::invalid_argument("horizon: shorter than one step dt");
    if (!(radius > 0.0) || !std::isfinite(radius))
        throw std::invalid_argument("radius: must be a finite number > 0");
    if (!(tolerance > 0.0)) throw std::invalid_argument("tolerance: must be > 0");
    if (!(attitude_limit > 0.0)) throw std::invalid_argument("attitude_limit: must be > 0");
}

TrialOutcome run_trial(const EpsilonSpec& spec, const State& e0) {
    spec.validate();
    return ClosedLoop(spec).run(e0);
}

TrialBatch run_trials(const EpsilonSpec& spec, std::uint64_t seed, std::uint64_t first,
                      std::int64_t count, int threads) {
    spec.validate();
    if (count < 0) throw std::invalid_argument("count: must be >= 0");
    const ClosedLoop loop(spec);
    TrialBatch out;
    out.first = first;
    out.initial_error.resize(count, 8);
    out.final_error.resize(count, 8);
    out.final_error_norm.resize(count);
    out.success.resize(count);
    out.crashed.resize(count);

    // Trials are handed out in small blocks; each writes only its own rows, so the result does
    // not depend on which thread ran which trial.
    constexpr std::int64_t kBlock = 16;
    std::atomic<std::int64_t> next{0};
    auto work = [&] {
        for (;;) {
            const std::int64_t begin = next.fetch_add(kBlock);
            if (begin >= count || cancel::requested()) return;  // a block takes about 2 ms
            const std::int64_t end = std::min(begin + kBlock, count);
            for (std::int64_t i = begin; i < end; ++i) {
                const State e0 = initial_error(seed, first + static_cast<std::uint64_t>(i),
                                               spec.radius);
                const TrialOutcome r = loop.run(e0);
                const double norm = r.final_error.norm();
                out.initial_error.row(i) = e0.transpose();
                out.final_error.row(i) = r.final_error.transpose();
                out.final_error_norm(i) = norm;
                out.crashed(i) = r.crashed;
                out.success(i) = !r.crashed && norm <= spec.tolerance;
            }
            cancel::advance(end - begin);
        }
    };
    int n = threads > 0 ? threads : static_cast<int>(std::thread::hardware_concurrency());
    n = static_cast<int>(std::clamp<std::int64_t>(n, 1, std::max<std::int64_t>(1, count / kBlock)));
    cancel::run_on_threads(n - 1, work);
    cancel::check();
    return out;
}

}  // namespace quadcap
