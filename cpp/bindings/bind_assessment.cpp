// Registration only: the assessment settings a simulation and a replay share, and their parts
// (logic in assessment.hpp, ekf.hpp).
#include <pybind11/eigen.h>
#include <pybind11/pybind11.h>
#include <pybind11/stl.h>

#include "quadcap/assessment.hpp"

namespace py = pybind11;
using namespace quadcap;

void bind_assessment(py::module_& m) {
    m.attr("MULTILINEAR_MAX_ROTORS") = kMultilinearMaxRotors;
    py::class_<EkfTuning>(m, "EkfTuning")
        .def(py::init<>())
        .def_readwrite("process", &EkfTuning::process)
        .def_readwrite("fault", &EkfTuning::fault)
        .def_readwrite("measurement", &EkfTuning::measurement)
        .def_readwrite("initial", &EkfTuning::initial);
    py::enum_<FitFamily>(m, "FitFamily")
        .value("quadratic", FitFamily::quadratic)
        .value("double_exponential", FitFamily::double_exponential)
        .value("fourier2", FitFamily::fourier2)
        .value("multilinear", FitFamily::multilinear);
    py::class_<RhoFit>(m, "RhoFit")
        .def(py::init<>())
        .def_readwrite("family", &RhoFit::family)
        .def_readwrite("coefficients", &RhoFit::coefficients)
        .def_readwrite("grid", &RhoFit::grid)
        .def_readwrite("values", &RhoFit::values)
        .def("__call__", &RhoFit::operator(), py::arg("tau"))
        .def("at", [](const RhoFit& f, const Eigen::VectorXd& k) { return f.at(k); }, py::arg("k"));
    py::class_<AssessmentSettings>(m, "AssessmentSettings")
        .def(py::init<>())
        .def_readwrite("ekf", &AssessmentSettings::ekf)
        .def_readwrite("guard_fraction", &AssessmentSettings::guard_fraction)
        .def_readwrite("tie_break", &AssessmentSettings::tie_break)
        .def_readwrite("fit", &AssessmentSettings::fit)
        .def_readwrite("epsilon", &AssessmentSettings::epsilon)
        .def_readwrite("capability_from_exact", &AssessmentSettings::capability_from_exact)
        .def_readwrite("state_scale", &AssessmentSettings::state_scale)
        .def_property(
            "margin",
            [](const AssessmentSettings& s) {
                return std::const_pointer_cast<FacetTable>(s.margin);
            },
            [](AssessmentSettings& s, std::shared_ptr<FacetTable> table) {
                s.margin = std::move(table);
            },
            "FacetTable of the exact margin (None: no exact margin)")
        .def("validate", &AssessmentSettings::validate, py::arg("rotors"));
}
