// Registration only: the scenario spec, the 1 kHz assessment loop (a run that advances a stretch
// of steps at a time) and its fault schedules (logic in scenario.hpp).
#include <pybind11/eigen.h>
#include <pybind11/pybind11.h>
#include <pybind11/stl.h>

#include <optional>

#include "quadcap/scenario.hpp"

namespace py = pybind11;
using namespace quadcap;

void bind_scenario(py::module_& m) {
    py::class_<HealthSchedule>(m, "HealthSchedule")
        .def(py::init<>())
        .def(py::init([](std::vector<double> t, std::vector<double> k) {
                 return HealthSchedule{std::move(t), std::move(k)};
             }),
             py::arg("times"), py::arg("health"))
        .def_readwrite("times", &HealthSchedule::times)
        .def_readwrite("health", &HealthSchedule::health)
        .def("at", &HealthSchedule::at, py::arg("t"));
    py::class_<ScenarioSpec>(m, "ScenarioSpec")
        .def(py::init<>())
        .def_readwrite("actuation", &ScenarioSpec::actuation)
        .def_readwrite("controller", &ScenarioSpec::controller)
        .def_readwrite("dt", &ScenarioSpec::dt)
        .def_readwrite("duration", &ScenarioSpec::duration)
        .def_readwrite("initial_state", &ScenarioSpec::initial_state)
        .def_readwrite("process_density", &ScenarioSpec::process_density)
        .def_readwrite("measurement_variance", &ScenarioSpec::measurement_variance)
        .def_readwrite("assessment", &ScenarioSpec::assessment)
        .def_readwrite("faults", &ScenarioSpec::faults)
        .def_readwrite("attitude_limit", &ScenarioSpec::attitude_limit)
        .def_readwrite("ground", &ScenarioSpec::ground)
        .def_property_readonly("steps", &ScenarioSpec::steps)
        .def("validate", &ScenarioSpec::validate);

    py::class_<StepProfile>(m, "StepProfile")
        .def_readonly("dynamics", &StepProfile::dynamics)
        .def_readonly("ekf", &StepProfile::ekf)
        .def_readonly("rotor_health", &StepProfile::rotor_health)
        .def_readonly("capability", &StepProfile::capability)
        .def_readonly("margin", &StepProfile::margin)
        .def_readonly("margin_worst", &StepProfile::margin_worst)
        .def_readonly("truth_margin", &StepProfile::truth_margin);
    py::class_<ScenarioResult>(m, "ScenarioResult")
        .def_readonly("time", &ScenarioResult::time)
        .def_readonly("x", &ScenarioResult::x)
        .def_readonly("k", &ScenarioResult::k)
        .def_readonly("x_hat", &ScenarioResult::x_hat)
        .def_readonly("d_hat", &ScenarioResult::d_hat)
        .def_readonly("k_hat", &ScenarioResult::k_hat)
        .def_readonly("f_c", &ScenarioResult::f_c)
        .def_readonly("capability", &ScenarioResult::capability)
        .def_readonly("rho_fit", &ScenarioResult::rho_fit)
        .def_readonly("rho_exact", &ScenarioResult::rho_exact)
        .def_readonly("rho_true", &ScenarioResult::rho_true)
        .def_readonly("process_noise", &ScenarioResult::process_noise)
        .def_readonly("measurement_noise", &ScenarioResult::measurement_noise)
        .def_readonly("crash_time", &ScenarioResult::crash_time)
        .def_readonly("crash_reason", &ScenarioResult::crash_reason)
        .def_readonly("profile", &ScenarioResult::profile)
        .def_readonly("margin_calls", &ScenarioResult::margin_calls)
        .def_readonly("margin_refills", &ScenarioResult::margin_refills);

    py::class_<ScenarioRun>(m, "ScenarioRun")
        .def(py::init([](ScenarioSpec spec, std::uint64_t seed, std::optional<Series> process_noise,
                         std::optional<Series> measurement_noise, bool profile) {
                 return std::make_unique<ScenarioRun>(
                     std::move(spec), seed, process_noise ? &*process_noise : nullptr,
                     measurement_noise ? &*measurement_noise : nullptr, profile);
             }),
             py::arg("spec"), py::arg("seed"), py::arg("process_noise") = py::none(),
             py::arg("measurement_noise") = py::none(), py::arg("profile") = false)
        .def("advance", &ScenarioRun::advance, py::arg("steps"),
             py::call_guard<py::gil_scoped_release>())
        .def_property_readonly("done", &ScenarioRun::done)
        .def_property_readonly("steps_done", &ScenarioRun::steps_done)
        .def_property_readonly("steps", &ScenarioRun::steps);
}
