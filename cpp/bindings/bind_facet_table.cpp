// Registration only: facet tables (logic in facet_table.hpp).
#include <pybind11/eigen.h>
#include <pybind11/pybind11.h>
#include <pybind11/stl.h>

#include <memory>

#include "bounds.hpp"
#include "quadcap/facet_table.hpp"

namespace py = pybind11;
using quadcap::CertifiedMargin;
using quadcap::FacetTable;
using quadcap::FacetTableBuild;
using quadcap::Matrix;
using quadcap::Vector;
using quadcap_bindings::Bounds;
using quadcap_bindings::per_rotor;

void bind_facet_table(py::module_& m) {
    py::class_<FacetTableBuild>(
        m, "FacetTableBuild", "Where a table build's time went (wall seconds) and each phase's work.")
        .def_readonly("zonotope", &FacetTableBuild::zonotope, "generators (before enumerating)")
        .def_readonly("enumeration", &FacetTableBuild::enumeration,
                      "planes visited and rows collected")
        .def_readonly("bounds", &FacetTableBuild::bounds, "pruning: per-rotor health bounds")
        .def_readonly("candidates", &FacetTableBuild::candidates,
                      "pruning: the candidates' dominance")
        .def_readonly("pairwise", &FacetTableBuild::pairwise,
                      "pruning: the survivors' dominance of each other")
        .def_readonly("nodes", &FacetTableBuild::nodes, "prefixes of generators extended")
        .def_readonly("planes", &FacetTableBuild::planes, "planes that closed a hyperplane")
        .def_readonly("sweeps", &FacetTableBuild::sweeps, "sweeps of the bounds' propagation")
        .def_readonly("survivors", &FacetTableBuild::survivors,
                      "pieces left after the candidates' dominance (-1: not run)");

    py::class_<FacetTable, std::shared_ptr<FacetTable>>(
        m, "FacetTable",
        "Exact margins under rotor damage k in [0, 1]^m (docs/method.md §4.4; rotor i's column\n"
        "of B_f is scaled by k_i). margin(k) equals the direct recomputation (recovery_degree or acai with\n"
        "B_f diag(k)) for every k, zeros and outside points included; clipped_margin(k) is\n"
        "max(margin(k), 0) from the pruned affine pieces. Sizes: subsets (all), size (rows: the\n"
        "hyperplanes spanned by generators), pieces (after pruning).")
        .def_static(
            "recovery",
            [](const Matrix& a, const Matrix& b, const Matrix& bf, const Bounds& lo,
               const Bounds& hi, const Vector& g, double t, int steps, int threads,
               std::int64_t max_rows) {
                const Vector f_min = per_rotor(lo, bf.cols()), f_max = per_rotor(hi, bf.cols());
                py::gil_scoped_release release;
                return std::make_shared<FacetTable>(a, b, bf, f_min, f_max, g, t, steps, threads,
                                                    max_rows);
            },
            py::arg("A"), py::arg("B"), py::arg("B_f"), py::arg("f_min"), py::arg("f_max"),
            py::arg("G"), py::arg("T"), py::arg("N"), py::arg("threads") = 0,
            py::arg("max_rows") = quadcap::kDefaultMaxRows,
            "Table of rho_T(k) for x' = A x + B (B_f diag(k) f - G).")
        .def_static(
            "acai",
            [](const Matrix& bf, const Bounds& lo, const Bounds& hi, const Vector& g) {
                return std::make_shared<FacetTable>(bf, per_rotor(lo, bf.cols()),
                                                    per_rotor(hi, bf.cols()), g);
            },
            py::arg("B_f"), py::arg("f_min"), py::arg("f_max"), py::arg("G"),
            "Table of ACAI(k) of G in {B_f diag(k) f}.")
        .def("margin", &FacetTable::margin, py::arg("k"),
             "Toolbox-convention margin at rotor health k (equals the direct recomputation).")
        .def(
            "margins",
            [](const FacetTable& t, const Matrix& k) {
                py::gil_scoped_release release;
                return t.margins(k);
            },
            py::arg("k"), "margin for each row of k (cases x m).")
        .def("clipped_margin", &FacetTable::clipped_margin, py::arg("k"),
             "max(margin(k), 0) from the pruned affine pieces (the paper's rho >= 0).")
        .def(
            "clipped_margins",
            [](const FacetTable& t, const Matrix& k) {
                py::gil_scoped_release release;
                return t.clipped_margins(k);
            },
            py::arg("k"), "clipped_margin for each row of k (cases x m).")
        .def_property_readonly("pieces", &FacetTable::pieces,
                               "affine pieces kept for clipped_margin (of 2 x size)")
        .def_property_readonly("health_low", &FacetTable::health_low,
                               "per-rotor k below which the clipped margin is 0")
        .def_property_readonly("health_high", &FacetTable::health_high,
                               "per-rotor k above which the clipped margin is 0")
        .def_property_readonly("build_profile", &FacetTable::build_profile,
                               "where the build's time went (FacetTableBuild)")
        .def_property_readonly("size", &FacetTable::size, "distinct rows kept")
        .def_property_readonly("subsets", &FacetTable::subsets, "C(M, n-1), all subsets")
        .def_property_readonly("rotors", &FacetTable::rotors)
        .def_property_readonly("dimension", &FacetTable::dimension)
        .def_property_readonly("weights", &FacetTable::weights, "W (size x m)")
        .def_property_readonly("centre_weights", &FacetTable::centre_weights, "a (size x m)")
        .def_property_readonly("centre_offsets", &FacetTable::centre_offsets, "b (size)")
        .def("__len__", &FacetTable::size);

    py::class_<CertifiedMargin>(
        m, "CertifiedMargin",
        "FacetTable.margin(k) along a path of k from a few certified candidate rows per call\n"
        "(Lipschitz certificate; a full pass over the table only when it runs out).")
        .def(py::init<std::shared_ptr<FacetTable>, int>(), py::arg("table"),
             py::arg("candidates") = 24)
        .def("__call__", &CertifiedMargin::operator(), py::arg("k"),
             "The exact margin at k (equal to table.margin(k)).")
        .def("reset", &CertifiedMargin::reset, "Forget the certificate.")
        .def_property_readonly("calls", &CertifiedMargin::calls)
        .def_property_readonly("refills", &CertifiedMargin::refills,
                               "refills per candidate level (level 0: full passes)");
}
