#include "quadcap/bounded_lsq.hpp"

namespace quadcap {

SmallVector bounded_least_squares(const Eigen::Ref<const Matrix>& a,
                                  const Eigen::Ref<const Vector>& b,
                                  const Eigen::Ref<const Vector>& lo,
                                  const Eigen::Ref<const Vector>& hi) {
    const int n = static_cast<int>(a.rows());
    const int m = static_cast<int>(a.cols());
    if (n > kMaxDim || m > kMaxDim) {
        throw std::invalid_argument("bounded least squares supports at most 16 rows and columns");
    }
    SmallVector x = lo;
    std::vector<bool> is_free(m, false);
    const double scale = std::max(1.0, a.cwiseAbs().maxCoeff() * (b.norm() + 1.0));
    const double tol = 1e-13 * scale;

    for (int outer = 0; outer < 10 * m + 10; ++outer) {
        const SmallVector w = a.transpose() * (b - a * x);  // minus the gradient
        int best = -1;
        double best_w = tol;
        for (int j = 0; j < m; ++j) {
            if (is_free[j] || hi(j) <= lo(j)) continue;
            const bool at_lo = x(j) <= lo(j);
            const double gain = at_lo ? w(j) : -w(j);
            if (gain > best_w) {
                best_w = gain;
                best = j;
            }
        }
        if (best < 0) break;  // Kuhn-Tucker conditions hold
        is_free[best] = true;

        for (;;) {  // solve on the free set, stepping back to the first bound that is crossed
            std::vector<int> free_idx;
            for (int j = 0; j < m; ++j)
                if (is_free[j]) free_idx.push_back(j);
            if (free_idx.empty()) break;
            const int f = static_cast<int>(free_idx.size());
            SmallMatrix af(n, f);
            SmallVector rhs = b - a * x;
            for (int i = 0; i < f; ++i) af.col(i) = a.col(free_idx[i]);
            const SmallVector step = af.colPivHouseholderQr().solve(rhs);
            double alpha = 1.0;
            for (int i = 0; i < f; ++i) {
                const int j = free_idx[i];
                const double target = x(j) + step(i);
                if (target < lo(j)) alpha = std::min(alpha, (lo(j) - x(j)) / step(i));
                if (target > hi(j)) alpha = std::min(alpha, (hi(j) - x(j)) / step(i));
            }
            alpha = std::max(alpha, 0.0);
            for (int i = 0; i < f; ++i) x(free_idx[i]) += alpha * step(i);
            if (alpha >= 1.0) break;
            for (int i = 0; i < f; ++i) {  // variables that reached a bound leave the free set
                const int j = free_idx[i];
                const double span = hi(j) - lo(j);
                if (x(j) <= lo(j) + 1e-14 * span) {
                    x(j) = lo(j);
                    is_free[j] = false;
                } else if (x(j) >= hi(j) - 1e-14 * span) {
                    x(j) = hi(j);
                    is_free[j] = false;
                }
            }
        }
    }
    return x;
}

}  // namespace quadcap
