// Registration only: ACAI, signed distance, Kalman rank (logic in controllability.hpp).
#include <pybind11/eigen.h>
#include <pybind11/pybind11.h>
#include <pybind11/stl.h>

#include "bounds.hpp"
#include "quadcap/controllability.hpp"

namespace py = pybind11;
using quadcap::Matrix;
using quadcap::Vector;
using quadcap_bindings::Bounds;
using quadcap_bindings::per_rotor;

void bind_controllability(py::module_& m) {
    m.def(
        "acai",
        [](const Matrix& bf, const Bounds& lo, const Bounds& hi, const Vector& g) {
            return quadcap::acai(bf, per_rotor(lo, bf.cols()), per_rotor(hi, bf.cols()), g);
        },
        py::arg("B_f"), py::arg("f_min"), py::arg("f_max"), py::arg("G"));
    m.def(
        "acai_batch",
        [](const Matrix& bf, const Bounds& lo, const Bounds& hi, const Vector& g,
           const Matrix& efficiencies) {
            py::gil_scoped_release release;
            return quadcap::acai_batch(bf, per_rotor(lo, bf.cols()), per_rotor(hi, bf.cols()), g,
                                       efficiencies);
        },
        py::arg("B_f"), py::arg("f_min"), py::arg("f_max"), py::arg("G"), py::arg("efficiencies"));
    m.def(
        "signed_distance",
        [](const Matrix& bf, const Bounds& lo, const Bounds& hi, const Vector& g) {
            return quadcap::signed_distance(bf, per_rotor(lo, bf.cols()), per_rotor(hi, bf.cols()),
                                            g);
        },
        py::arg("B_f"), py::arg("f_min"), py::arg("f_max"), py::arg("G"));
    m.def("kalman_rank", &quadcap::kalman_rank, py::arg("A"), py::arg("B"));
}
