// The compiled core of quadcap: each concept registers itself from its own bind_*.cpp.
#include <pybind11/pybind11.h>

namespace py = pybind11;

void bind_controllability(py::module_& m);
void bind_bounded_lsq(py::module_& m);
void bind_recovery(py::module_& m);
void bind_facet_table(py::module_& m);
void bind_controller(py::module_& m);
void bind_actuation(py::module_& m);
void bind_assessment(py::module_& m);
void bind_scenario(py::module_& m);
void bind_montecarlo(py::module_& m);
void bind_replay(py::module_& m);
void bind_cancel(py::module_& m);

PYBIND11_MODULE(_core, m) {
    m.doc() = "quadcap's C++ core (Eigen); the public API is the quadcap package";
    // Types first, then the specs that hold them (so signatures and stubs name them).
    bind_controllability(m);
    bind_bounded_lsq(m);
    bind_recovery(m);
    bind_facet_table(m);
    bind_controller(m);
    bind_actuation(m);
    bind_assessment(m);
    bind_scenario(m);
    bind_montecarlo(m);
    bind_replay(m);
    bind_cancel(m);
}
