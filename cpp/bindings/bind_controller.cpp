// Registration only: the rigid-body model and the hover controllers (logic in dynamics.hpp and
// controller.hpp). Registered before the loops whose specs hold them.
#include <pybind11/eigen.h>
#include <pybind11/pybind11.h>

#include "quadcap/controller.hpp"
#include "quadcap/dynamics.hpp"

namespace py = pybind11;
using namespace quadcap;

void bind_controller(py::module_& m) {
    py::class_<RigidBody>(m, "RigidBody")
        .def(py::init<>())
        .def_readwrite("mass", &RigidBody::mass)
        .def_readwrite("gravity", &RigidBody::gravity)
        .def_readwrite("inertia", &RigidBody::inertia);
    m.def("state_derivative", &state_derivative, py::arg("body"), py::arg("x"), py::arg("u"));
    m.def("state_jacobian", &state_jacobian, py::arg("body"), py::arg("x"), py::arg("u"));
    m.def("rk4_step", &rk4_step, py::arg("body"), py::arg("x"), py::arg("u"), py::arg("dt"));
    py::class_<PdGains>(m, "PdGains")
        .def(py::init<>())
        .def_readwrite("kp", &PdGains::kp)
        .def_readwrite("kd", &PdGains::kd);
    py::class_<HoverReference>(m, "HoverReference")
        .def(py::init<>())
        .def_readwrite("h", &HoverReference::h)
        .def_readwrite("psi", &HoverReference::psi);
    py::enum_<ControllerType>(m, "ControllerType")
        .value("pd", ControllerType::pd)
        .value("lqr", ControllerType::lqr);
    py::class_<ControllerSpec>(m, "ControllerSpec")
        .def(py::init<>())
        .def_readwrite("type", &ControllerSpec::type)
        .def_readwrite("gains", &ControllerSpec::gains)
        .def_readwrite("lqr_gain", &ControllerSpec::lqr_gain)
        .def_readwrite("reference", &ControllerSpec::reference)
        .def("control", &ControllerSpec::control, py::arg("body"), py::arg("x"))
        .def("validate", &ControllerSpec::validate);
    m.def("pd_control", &pd_control, py::arg("body"), py::arg("gains"), py::arg("reference"),
          py::arg("x"));
    m.def("lqr_control", &lqr_control, py::arg("body"), py::arg("K"), py::arg("reference"),
          py::arg("x"));
}
