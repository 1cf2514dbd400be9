// Binding helper: thrust bounds arrive as a scalar (every rotor) or one value per rotor.
#pragma once

#include <pybind11/eigen.h>
#include <pybind11/stl.h>

#include <variant>

#include "quadcap/zonotope.hpp"

namespace quadcap_bindings {

using Bounds = std::variant<double, quadcap::Vector>;

inline quadcap::Vector per_rotor(const Bounds& b, Eigen::Index m) {
    if (const double* s = std::get_if<double>(&b)) return quadcap::Vector::Constant(m, *s);
    return std::get<quadcap::Vector>(b);
}

}  // namespace quadcap_bindings
