// Registration only: the replay of a recorded flight (logic in replay.hpp).
#include <pybind11/eigen.h>
#include <pybind11/pybind11.h>
#include <pybind11/stl.h>

#include "quadcap/replay.hpp"

#include <optional>

namespace py = pybind11;
using namespace quadcap;

void bind_replay(py::module_& m) {
    py::class_<ReplaySpec>(m, "ReplaySpec")
        .def(py::init<>())
        .def_readwrite("actuation", &ReplaySpec::actuation)
        .def_readwrite("dt", &ReplaySpec::dt)
        .def_readwrite("assessment", &ReplaySpec::assessment)
        .def_readwrite("smooth", &ReplaySpec::smooth,
                       "Also the fixed-interval smoothed estimate (False: those series are empty)")
        .def_readwrite("follow_commands", &ReplaySpec::follow_commands,
                       "d moves with the commands at the estimated health (False: the paper's "
                       "random walk alone)")
        .def("validate", &ReplaySpec::validate);
    py::class_<ReplayResult>(m, "ReplayResult")
        .def_readonly("x_hat", &ReplayResult::x_hat)
        .def_readonly("d_hat", &ReplayResult::d_hat)
        .def_readonly("k_hat", &ReplayResult::k_hat)
        .def_readonly("k_std", &ReplayResult::k_std)
        .def_readonly("capability", &ReplayResult::capability)
        .def_readonly("rho_fit", &ReplayResult::rho_fit)
        .def_readonly("rho_exact", &ReplayResult::rho_exact)
        .def_readonly("x_error", &ReplayResult::x_error)
        .def_readonly("innovation", &ReplayResult::innovation)
        .def_readonly("innovation_variance", &ReplayResult::innovation_variance)
        .def_readonly("x_smooth", &ReplayResult::x_smooth)
        .def_readonly("d_smooth", &ReplayResult::d_smooth)
        .def_readonly("k_smooth", &ReplayResult::k_smooth)
        .def_readonly("k_std_smooth", &ReplayResult::k_std_smooth)
        .def_readonly("capability_smooth", &ReplayResult::capability_smooth)
        .def_readonly("rho_fit_smooth", &ReplayResult::rho_fit_smooth)
        .def_readonly("rho_exact_smooth", &ReplayResult::rho_exact_smooth)
        .def_readonly("x_error_smooth", &ReplayResult::x_error_smooth)
        .def_readonly("failure_time", &ReplayResult::failure_time)
        .def_readonly("smoothing_seconds", &ReplayResult::smoothing_seconds,
                      "Wall time of the backward pass alone, s (0 without smoothing)");
    m.def(
        "run_replay",
        [](const ReplaySpec& spec, const Eigen::Ref<const Series>& measured,
           const Eigen::Ref<const Series>& thrust, const std::optional<Series>& reference,
           const std::optional<Series>& walk) {
            py::gil_scoped_release release;
            return run_replay(spec, measured, thrust, reference ? *reference : Series(0, 8),
                              walk ? *walk : Series(0, 0));
        },
        py::arg("spec"), py::arg("measured"), py::arg("thrust"), py::arg("reference") = py::none(),
        py::arg("walk") = py::none(),
        "The assessment driven by measured states (N x 8) and thrust commands (N x m, N); "
        "reference: N x 8 set-points of P (NaN: level flight along the estimate), or None; "
        "walk: N x m factors on each rotor's share of the fault walk R_d, or None (all 1).");
}
