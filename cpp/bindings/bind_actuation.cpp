// Registration only: the airframe's actuation every loop's spec holds, and the rotor limit
// (logic in actuation.hpp, rotor_limit.hpp).
#include <pybind11/eigen.h>
#include <pybind11/pybind11.h>

#include "quadcap/actuation.hpp"

namespace py = pybind11;
using namespace quadcap;

void bind_actuation(py::module_& m) {
    m.attr("MAX_ROTORS") = kMaxRotors;
    py::class_<Actuation>(m, "Actuation")
        .def(py::init<>())
        .def_readwrite("body", &Actuation::body)
        .def_readwrite("B_f", &Actuation::B_f)
        .def_readwrite("f_min", &Actuation::f_min)
        .def_readwrite("f_max", &Actuation::f_max)
        .def_property_readonly("rotors", &Actuation::rotors)
        .def("validate", &Actuation::validate);
}
