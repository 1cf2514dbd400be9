#include "quadcap/zonotope.hpp"

namespace quadcap {

double binomial(int n, int k) {
    if (k < 0 || k > n) return 0.0;
    double r = 1.0;
    for (int i = 1; i <= k; ++i) r = r * (n - k + i) / i;
    return std::round(r);
}

double zonotope_margin(const Matrix& generators, const Vector& centre, const Vector& point,
                       int threads) {
    MarginAccumulator proto;
    proto.generators = &generators;
    proto.offset = centre - point;
    if (threads <= 1) {
        for_each_facet_normal(generators, 0, static_cast<int>(generators.cols()), proto);
        return proto.toolbox_margin();
    }
    const auto parts = enumerate_facet_normals(generators, proto, threads);
    MarginAccumulator total = proto;
    for (const auto& p : parts) total.merge(p);
    return total.toolbox_margin();
}

}  // namespace quadcap

namespace quadcap {

int resolve_threads(int threads) {
    if (threads > 0) return threads;
    return std::max(1u, std::thread::hardware_concurrency());
}

double zonotope_margin_planes(const Matrix& generators, const Vector& centre, const Vector& point,
                              int threads) {
    if (generators.rows() < 2) return zonotope_margin(generators, centre, point, 1);
    const Matrix offset = centre - point;
    const auto parts = enumerate_facet_planes(generators, offset, PlaneMarginAccumulator{},
                                              resolve_threads(threads));
    PlaneMarginAccumulator total;
    for (const auto& p : parts) total.merge(p);
    return total.toolbox_margin();
}

}  // namespace quadcap
