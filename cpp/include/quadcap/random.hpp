// Portable random numbers: the same sequence for the same seed on every platform and standard
// library (std::normal_distribution and friends are implementation-defined).
#pragma once

#include <cmath>
#include <cstdint>

namespace quadcap {

// Uniform deviates in [0, 1) from 53 random bits, and standard normal deviates by Marsaglia's
// polar method, on top of any engine whose operator() returns 64 random bits.
template <class Engine>
class Deviates {
public:
    explicit Deviates(Engine engine) : engine_(engine) {}
    double uniform() { return static_cast<double>(engine_() >> 11) * 0x1.0p-53; }
    double normal() {
        if (has_spare_) {
            has_spare_ = false;
            return spare_;
        }
        double u, v, s;
        do {
            u = 2.0 * uniform() - 1.0;
            v = 2.0 * uniform() - 1.0;
            s = u * u + v * v;
        } while (s >= 1.0 || s == 0.0);
        const double scale = std::sqrt(-2.0 * std::log(s) / s);
        spare_ = v * scale;
        has_spare_ = true;
        return u * scale;
    }

private:
    Engine engine_;
    double spare_ = 0.0;
    bool has_spare_ = false;
};

// SplitMix64 (Steele, Lea, Flood 2014) whose starting state is a hash of (seed, stream): a
// counter-based stream per Monte-Carlo trial, cheap to create.
class SplitMix64 {
public:
    SplitMix64(std::uint64_t seed, std::uint64_t stream)
        : state_(mix(mix(seed) + (stream + 1) * kGolden)) {}
    std::uint64_t operator()() {
        state_ += kGolden;
        return mix(state_);
    }

private:
    static constexpr std::uint64_t kGolden = 0x9E3779B97F4A7C15ULL;
    // SplitMix64's output function (a 64-bit finaliser).
    static std::uint64_t mix(std::uint64_t z) {
        z = (z ^ (z >> 30)) * 0xBF58476D1CE4E5B9ULL;
        z = (z ^ (z >> 27)) * 0x94D049BB133111EBULL;
        return z ^ (z >> 31);
    }
    std::uint64_t state_;
};

}  // namespace quadcap
