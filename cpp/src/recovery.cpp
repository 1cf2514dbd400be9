#include "quadcap/recovery.hpp"

#include <unsupported/Eigen/MatrixFunctions>

#include <sstream>


namespace quadcap {

namespace {

std::string shape(const Matrix& m) {
    return std::to_string(m.rows()) + " x " + std::to_string(m.cols());
}

std::string number(double x) {
    std::ostringstream s;
    s << x;
    return s.str();
}

}  // namespace

Discretisation zero_order_hold(const Matrix& a, const Matrix& b, double dt) {
    const auto n = a.rows(), p = b.cols();
    Matrix aug = Matrix::Zero(n + p, n + p);
    aug.topLeftCorner(n, n) = a * dt;
    aug.topRightCorner(n, p) = b * dt;
    const Matrix e = aug.exp();
    return {e.topLeftCorner(n, n), e.topRightCorner(n, p)};
}

void check_recovery_system(const Matrix& a, const Matrix& b, const Matrix& bf,
                           const Vector& f_min, const Vector& f_max, const Vector& g, double t,
                           int steps) {
    if (a.rows() != a.cols() || a.rows() < 1 || a.rows() > kMaxDim)
        throw std::invalid_argument("A: expected a square matrix with 1 to 16 rows, got " +
                                    shape(a));
    if (b.rows() != a.rows())
        throw std::invalid_argument("B: expected " + std::to_string(a.rows()) +
                                    " rows (one per state), got " + shape(b));
    if (bf.rows() != b.cols())
        throw std::invalid_argument("B_f: expected " + std::to_string(b.cols()) +
                                    " rows (one per column of B), got " + shape(bf));
    if (bf.cols() < 1) throw std::invalid_argument("B_f: expected at least one rotor (column)");
    if (f_min.size() != bf.cols() || f_max.size() != bf.cols())
        throw std::invalid_argument("f_min, f_max: expected a scalar or " +
                                    std::to_string(bf.cols()) +
                                    " entries (one per column of B_f)");
    if (g.size() != bf.rows())
        throw std::invalid_argument("G: expected " + std::to_string(bf.rows()) +
                                    " entries (one per row of B_f), got " +
                                    std::to_string(g.size()));
    if (!a.allFinite()) throw std::invalid_argument("A: must be finite (no NaN or inf)");
    if (!b.allFinite()) throw std::invalid_argument("B: must be finite (no NaN or inf)");
    if (!bf.allFinite()) throw std::invalid_argument("B_f: must be finite (no NaN or inf)");
    if (!f_min.allFinite() || !f_max.allFinite())
        throw std::invalid_argument("f_min, f_max: must be finite (no NaN or inf)");
    if (!g.allFinite()) throw std::invalid_argument("G: must be finite (no NaN or inf)");
    for (Eigen::Index j = 0; j < bf.cols(); ++j)
        if (f_min(j) > f_max(j))
            throw std::invalid_argument("f_min > f_max for rotor " + std::to_string(j + 1) +
                                        ": must satisfy f_min <= f_max");
    if (!(t > 0.0) || !std::isfinite(t))
        throw std::invalid_argument("T: expected a finite horizon > 0 s, got " + number(t));
    if (steps < 1) throw std::invalid_argument("N: expected at least 1 step, got " +
                                               std::to_string(steps));
}

RecoveryZonotope recovery_zonotope(const Matrix& a, const Matrix& b, const Matrix& bf,
                                   const Vector& f_min, const Vector& f_max, const Vector& g,
                                   double t, int steps) {
    check_recovery_system(a, b, bf, f_min, f_max, g, t, steps);
    const double dt = t / steps;
    const Discretisation zoh = zero_order_hold(a, b, dt);
    const Eigen::PartialPivLU<Matrix> lu(zoh.ad);
    const double rcond = lu.rcond();
    if (!zoh.ad.allFinite() || !(rcond > 1e-13))
        throw std::invalid_argument("A: the discretisation e^(A dt) at dt = T/N = " + number(dt) +
                                    " s is numerically singular (reciprocal condition " +
                                    number(rcond) + ")");
    const auto n = a.rows(), m = bf.cols();
    RecoveryZonotope z;
    z.generators.resize(n, steps * m);
    z.centre_per_rotor = Matrix::Zero(n, m);
    z.centre_fixed = Vector::Zero(n);
    z.rotor_of.resize(steps * m);
    const Vector half = 0.5 * (f_max - f_min), mid = 0.5 * (f_max + f_min);
    Matrix e = lu.solve(zoh.bd);  // Ad^-(k+1) Bd for k = 0, 1, ...
    for (int k = 0; k < steps; ++k) {
        const Matrix eb = e * bf;  // n x m
        for (Eigen::Index i = 0; i < m; ++i) {
            z.generators.col(i * steps + k) = -eb.col(i) * half(i);
            z.rotor_of[i * steps + k] = static_cast<int>(i);
        }
        z.centre_per_rotor -= eb * mid.asDiagonal();
        z.centre_fixed += e * g;
        if (k + 1 < steps) e = lu.solve(e);
    }
    if (!z.generators.allFinite() || !z.centre_per_rotor.allFinite() ||
        !z.centre_fixed.allFinite())
        throw std::invalid_argument("N: Ad^-N overflows at dt = T/N = " + number(dt) +
                                    " s (A too stiff for this horizon)");
    return z;
}

double recovery_degree(const Matrix& a, const Matrix& b, const Matrix& bf, const Vector& f_min,
                       const Vector& f_max, const Vector& g, double t, int steps, int threads) {
    const RecoveryZonotope z = recovery_zonotope(a, b, bf, f_min, f_max, g, t, steps);
    return zonotope_margin(z.generators, z.centre(), Vector::Zero(a.rows()), threads);
}

}  // namespace quadcap
