// Registration only: ZOH discretisation, recovery zonotope, rho_T (logic in recovery.hpp).
#include <pybind11/eigen.h>
#include <pybind11/pybind11.h>
#include <pybind11/stl.h>

#include "bounds.hpp"
#include "quadcap/recovery.hpp"

namespace py = pybind11;
using quadcap::Matrix;
using quadcap::Vector;
using quadcap_bindings::Bounds;
using quadcap_bindings::per_rotor;

void bind_recovery(py::module_& m) {
    m.def(
        "zero_order_hold",
        [](const Matrix& a, const Matrix& b, double dt) {
            const auto zoh = quadcap::zero_order_hold(a, b, dt);
            return py::make_tuple(zoh.ad, zoh.bd);
        },
        py::arg("A"), py::arg("B"), py::arg("dt"),
        "(Ad, Bd) = zero-order-hold discretisation of x' = A x + B u with step dt.");
    m.def(
        "recovery_zonotope",
        [](const Matrix& a, const Matrix& b, const Matrix& bf, const Bounds& lo, const Bounds& hi,
           const Vector& g, double t, int steps) {
            const auto z = quadcap::recovery_zonotope(a, b, bf, per_rotor(lo, bf.cols()),
                                                      per_rotor(hi, bf.cols()), g, t, steps);
            return py::make_tuple(z.generators, z.centre());
        },
        py::arg("A"), py::arg("B"), py::arg("B_f"), py::arg("f_min"), py::arg("f_max"),
        py::arg("G"), py::arg("T"), py::arg("N"),
        "(generators n x N*m, centre n) of the N-step recoverable set; rotor i's generators are "
        "columns i*N .. i*N+N-1.");
    m.def(
        "recovery_degree",
        [](const Matrix& a, const Matrix& b, const Matrix& bf, const Bounds& lo, const Bounds& hi,
           const Vector& g, double t, int steps, int threads) {
            const Vector f_min = per_rotor(lo, bf.cols()), f_max = per_rotor(hi, bf.cols());
            py::gil_scoped_release release;
            return quadcap::recovery_degree(a, b, bf, f_min, f_max, g, t, steps, threads);
        },
        py::arg("A"), py::arg("B"), py::arg("B_f"), py::arg("f_min"), py::arg("f_max"),
        py::arg("G"), py::arg("T"), py::arg("N"), py::arg("threads") = 0,
        "rho_T, toolbox-convention margin of the origin in the N-step recoverable set.");
    m.def(
        "zonotope_margin",
        [](const Matrix& generators, const Vector& centre, const Vector& point, int threads) {
            py::gil_scoped_release release;
            return quadcap::zonotope_margin(generators, centre, point, threads);
        },
        py::arg("generators"), py::arg("centre"), py::arg("point"), py::arg("threads") = 0,
        "Toolbox-convention margin of point in the zonotope centre + generators [-1, 1]^M.");
    m.def("binomial", &quadcap::binomial, py::arg("n"), py::arg("k"));
}
