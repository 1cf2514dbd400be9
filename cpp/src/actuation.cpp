#include "quadcap/actuation.hpp"

#include <stdexcept>
#include <string>

namespace quadcap {

void Actuation::validate() const {
    const auto m = B_f.cols();
    if (B_f.rows() != 4) throw std::invalid_argument("B_f: expected 4 rows [T, L, M, N]");
    if (m < 4 || m > kMaxRotors)
        throw std::invalid_argument("B_f: expected 4 to " + std::to_string(kMaxRotors) +
                                    " rotors (columns)");
    if (f_min.size() != m || f_max.size() != m)
        throw std::invalid_argument("f_min, f_max: expected one entry per rotor");
    if (!(body.mass > 0.0) || !(body.inertia.minCoeff() > 0.0))
        throw std::invalid_argument("body: mass and inertia must be > 0");
}

}  // namespace quadcap
