// Registration only: the epsilon Monte Carlo (logic in montecarlo.hpp).
#include <pybind11/eigen.h>
#include <pybind11/pybind11.h>

#include "quadcap/montecarlo.hpp"

namespace py = pybind11;
using namespace quadcap;

void bind_montecarlo(py::module_& m) {
    m.def("initial_error", &initial_error, py::arg("seed"), py::arg("trial"), py::arg("radius"));

    py::class_<EpsilonSpec>(m, "EpsilonSpec")
        .def(py::init<>())
        .def_readwrite("actuation", &EpsilonSpec::actuation)
        .def_readwrite("controller", &EpsilonSpec::controller)
        .def_readwrite("dt", &EpsilonSpec::dt)
        .def_readwrite("horizon", &EpsilonSpec::horizon)
        .def_readwrite("radius", &EpsilonSpec::radius)
        .def_readwrite("tolerance", &EpsilonSpec::tolerance)
        .def_readwrite("attitude_limit", &EpsilonSpec::attitude_limit)
        .def_property_readonly("steps", &EpsilonSpec::steps)
        .def("validate", &EpsilonSpec::validate);

    py::class_<TrialOutcome>(m, "TrialOutcome")
        .def_readonly("final_error", &TrialOutcome::final_error)
        .def_readonly("crashed", &TrialOutcome::crashed);
    m.def(
        "run_trial",
        [](const EpsilonSpec& spec, const State& e0) {
            py::gil_scoped_release release;
            return run_trial(spec, e0);
        },
        py::arg("spec"), py::arg("e0"));

    py::class_<TrialBatch>(m, "TrialBatch")
        .def_readonly("first", &TrialBatch::first)
        .def_readonly("initial_error", &TrialBatch::initial_error)
        .def_readonly("final_error", &TrialBatch::final_error)
        .def_readonly("final_error_norm", &TrialBatch::final_error_norm)
        .def_readonly("success", &TrialBatch::success)
        .def_readonly("crashed", &TrialBatch::crashed)
        .def_property_readonly("successes", &TrialBatch::successes);
    m.def(
        "run_trials",
        [](const EpsilonSpec& spec, std::uint64_t seed, std::uint64_t first, std::int64_t count,
           int threads) {
            py::gil_scoped_release release;
            return run_trials(spec, seed, first, count, threads);
        },
        py::arg("spec"), py::arg("seed"), py::arg("first"), py::arg("count"),
        py::arg("threads") = 0);
}
