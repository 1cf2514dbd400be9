#include "quadcap/controllability.hpp"

#include "quadcap/bounded_lsq.hpp"
#include "quadcap/facet_table.hpp"

namespace quadcap {

namespace {

std::string shape(MatrixRef m) {
    return std::to_string(m.rows()) + " x " + std::to_string(m.cols());
}

}  // namespace

double acai(MatrixRef bf, VectorRef f_min, VectorRef f_max, VectorRef g) {
    check_attainable_set(bf, f_min, f_max, g);
    const Matrix generators = attainable_generators(bf, f_min, f_max);
    const Vector centre = attainable_centre(bf, f_min, f_max);
    return zonotope_margin(generators, centre, g, 1);
}

Vector acai_batch(MatrixRef bf, VectorRef f_min, VectorRef f_max, VectorRef g,
                  MatrixRef efficiencies) {
    check_attainable_set(bf, f_min, f_max, g);
    if (efficiencies.cols() != bf.cols())
        throw std::invalid_argument("efficiencies: expected " + std::to_string(bf.cols()) +
                                    " columns (one per rotor), got " + shape(efficiencies));
    // The ACAI facet table evaluates the toolbox value at every efficiency vector in [0, 1]^m,
    // dead rotors included, without enumerating again (docs/method.md §4.4).
    return FacetTable(bf, f_min, f_max, g).margins(efficiencies);
}

double signed_distance(MatrixRef bf, VectorRef f_min, VectorRef f_max,
                       VectorRef g) {
    const double margin = acai(bf, f_min, f_max, g);
    if (margin > 0.0) return margin;  // inside: the least facet distance is the Euclidean one
    const SmallVector f = bounded_least_squares(bf, g, f_min, f_max);
    const double distance = (bf * f - g).norm();
    return distance < kZeroMargin ? 0.0 : -distance;
}

int kalman_rank(MatrixRef a, MatrixRef b) {
    if (a.rows() != a.cols()) throw std::invalid_argument("A: must be square, got " + shape(a));
    if (b.rows() != a.rows())
        throw std::invalid_argument("B: expected " + std::to_string(a.rows()) + " rows, got " +
                                    shape(b));
    const auto n = a.rows();
    Matrix ctrb(n, n * b.cols());
    Matrix block = b;
    for (Eigen::Index k = 0; k < n; ++k) {
        ctrb.middleCols(k * b.cols(), b.cols()) = block;
        block = a * block;
    }
    Eigen::ColPivHouseholderQR<Matrix> qr(ctrb);
    qr.setThreshold(1e-10);
    return static_cast<int>(qr.rank());
}

}  // namespace quadcap
