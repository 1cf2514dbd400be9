// Registration only: ACAI, signed distance, Kalman rank (logic in controllability.hpp).
#include <pybind11/eigen.h>
#include <pybind11/pybind11.h>

#include "bounds.hpp"
#include "quadcap/controllability.hpp"

namespace py = pybind11;
using quadcap_bindings::Bounds;
using quadcap_bindings::per_rotor;
using quadcap_bindings::Rows;
using quadcap_bindings::Values;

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
