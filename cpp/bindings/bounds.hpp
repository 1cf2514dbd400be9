// Binding helpers shared by the bind_*.cpp files: argument types and the thrust-bound shapes.
#pragma once

#include <pybind11/eigen.h>
#include <pybind11/numpy.h>

#include <stdexcept>

#include "quadcap/zonotope.hpp"

namespace quadcap_bindings {

namespace py = pybind11;

// NumPy's C-order arrays map onto row-major Refs without a copy in the caster (the cheap path).
using Rows =
    Eigen::Ref<const Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>>;
using Values = Eigen::Ref<const quadcap::Vector>;

// Thrust bounds arrive as a scalar (every rotor) or one value per rotor.
using Bounds = py::array_t<double, py::array::c_style | py::array::forcecast>;

inline quadcap::Vector per_rotor(const Bounds& b, Eigen::Index m) {
    if (b.ndim() == 0) return quadcap::Vector::Constant(m, *b.data());
    if (b.ndim() != 1) throw std::invalid_argument("f_min, f_max: expected a scalar or a 1-D array");
    return Eigen::Map<const quadcap::Vector>(b.data(), b.size());
}

}  // namespace quadcap_bindings
