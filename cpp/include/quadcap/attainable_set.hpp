// The attainable virtual controls Omega = {B_f f : f_min <= f <= f_max} as a zonotope
// (docs/method.md §4.1): the checks of its data, its generators and its centre. Below both the
// controllability measures (controllability.hpp) and the facet tables (facet_table.hpp).
#pragma once

#include "quadcap/zonotope.hpp"

namespace quadcap {

// Checks shapes and values of (B_f, f_min, f_max, G); throws std::invalid_argument naming the
// offending argument. f_min and f_max have one entry per column of B_f.
void check_attainable_set(MatrixRef bf, VectorRef f_min, VectorRef f_max, VectorRef g);

// Omega's generators: B_f's columns scaled by the thrust half-widths.
inline Matrix attainable_generators(MatrixRef bf, VectorRef f_min, VectorRef f_max) {
    return bf * (0.5 * (f_max - f_min)).asDiagonal();
}

// Omega's centre: B_f times the mid-range thrusts.
inline Vector attainable_centre(MatrixRef bf, VectorRef f_min, VectorRef f_max) {
    return bf * (0.5 * (f_max + f_min));
}

}  // namespace quadcap
