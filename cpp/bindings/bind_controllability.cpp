// Registration only: ACAI, signed distance, Kalman rank (logic in controllability.hpp).
#include <pybind11/eigen.h>
#include <pybind11/pybind11.h>
#include <pybind11/numpy.h>

#include "quadcap/controllability.hpp"

namespace py = pybind11;
using quadcap::Matrix;
using quadcap::Vector;
// NumPy's C-order arrays map onto row-major Refs without a copy in the caster (the cheap path).
using Rows = Eigen::Ref<const Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>>;
using Values = Eigen::Ref<const Vector>;

namespace {

// Thrust bounds arrive as a scalar (every rotor) or one value per rotor.
using Bounds = py::array_t<double, py::array::c_style | py::array::forcecast>;

Vector per_rotor(const Bounds& b, Eigen::Index m) {
    if (b.ndim() == 0) return Vector::Constant(m, *b.data());
    if (b.ndim() != 1) throw std::invalid_argument("f_min, f_max: expected a scalar or a 1-D array");
    return Eigen::Map<const Vector>(b.data(), b.size());
}

}  // namespace

void bind_controllability(py::module_& m) {
    m.def(
        "acai",
        [](const Rows& bf, const Bounds& lo, const Bounds& hi, const Values& g) {
            return quadcap::acai(bf, per_rotor(lo, bf.cols()), per_rotor(hi, bf.cols()), g);
        },
        py::arg("B_f"), py::arg("f_min"), py::arg("f_max"), py::arg("G"));
    m.def(
        "acai_batch",
        [](const Rows& bf, const Bounds& lo, const Bounds& hi, const Values& g,
           const Rows& efficiencies) {
            py::gil_scoped_release release;
            return quadcap::acai_batch(bf, per_rotor(lo, bf.cols()), per_rotor(hi, bf.cols()), g,
                                       efficiencies);
        },
        py::arg("B_f"), py::arg("f_min"), py::arg("f_max"), py::arg("G"), py::arg("efficiencies"));
    m.def(
        "signed_distance",
        [](const Rows& bf, const Bounds& lo, const Bounds& hi, const Values& g) {
            return quadcap::signed_distance(bf, per_rotor(lo, bf.cols()), per_rotor(hi, bf.cols()),
                                            g);
        },
        py::arg("B_f"), py::arg("f_min"), py::arg("f_max"), py::arg("G"));
    m.def(
        "kalman_rank", [](const Rows& a, const Rows& b) { return quadcap::kalman_rank(a, b); },
        py::arg("A"), py::arg("B"));
}
