#include "quadcap/zonotope.hpp"

namespace quadcap {

double binomial(int n, int k) {
    if (k < 0 || k > n) return 0.0;
    double r = 1.0;
    for (int i = 1; i <= k; ++i) r = r * (n - k + i) / i;
    return std::round(r);
}

int resolve_threads(int threads) {
    if (threads > 0) return threads;
    return std::max(1u, std::thread::hardware_concurrency());
}

double zonotope_margin(const Matrix& generators, const Vector& centre, const Vector& point,
                       int threads) {
    PlaneMarginAccumulator total;
    if (generators.rows() == 1) {  // an interval: the single, empty subset with normal 1
        total.min_d = generators.cwiseAbs().sum() - std::abs(centre(0) - point(0));
        total.min_abs_d = std::abs(total.min_d);
        total.facets = 1;
        return total.toolbox_margin();
    }
    const Matrix offset = centre - point;
    const auto parts = enumerate_facet_planes(generators, offset, PlaneMarginAccumulator{},
                                              resolve_threads(threads));
    for (const auto& p : parts) total.merge(p);
    return total.toolbox_margin();
}

}  // namespace quadcap
