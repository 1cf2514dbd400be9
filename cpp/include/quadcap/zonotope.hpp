// Zonotopes {c + sum_j t_j g_j : |t_j| <= 1} and the margin of a point inside one.
//
// Every facet of a full-dimensional zonotope in R^n is spanned by n-1 of its generators, so the
// margin (distance of an interior point to the boundary, docs/method.md §4.2) is a minimum over
// the subsets
// of n-1 generators whose rank is n-1. This header enumerates those subsets depth first, in
// coordinates of the orthogonal complement of the columns chosen so far: a column that falls into
// the span of its predecessors cuts off its whole subtree (every superset is rank deficient),
// which is the exact pruning of docs/method.md §4.2's rank check.
#pragma once

#include <Eigen/Dense>

#include "quadcap/cancel.hpp"

#include <algorithm>
#include <array>
#include <atomic>
#include <cmath>
#include <cstdint>
#include <limits>
#include <stdexcept>
#include <string>
#include <thread>
#include <type_traits>
#include <utility>
#include <vector>

namespace quadcap {

using Matrix = Eigen::MatrixXd;
using Vector = Eigen::VectorXd;
// Function boundaries take Eigen::Ref, so callers pass blocks and maps without copies.
using MatrixRef = const Eigen::Ref<const Matrix>&;
using VectorRef = const Eigen::Ref<const Vector>&;

// State dimensions stay small (<= 16).
constexpr int kMaxDim = 16;
using SmallMatrix = Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, 0, kMaxDim, kMaxDim>;
using SmallVector = Eigen::Matrix<double, Eigen::Dynamic, 1, 0, kMaxDim, 1>;
using Subset = std::array<int, kMaxDim>;

// A subset's projected column counts as independent when it keeps this fraction of its length.
constexpr double kRankTolerance = 1e-10;
// Margins smaller than this in magnitude are reported as 0 (the published toolbox's threshold).
constexpr double kZeroMargin = 1e-10;

// The published toolbox's convention from the least d_S and the least |d_S| over `facets`
// facets: min d_S inside, -min |d_S| outside, 0 near the boundary and 0 when the zonotope has no
// interior (no subset of full rank).
inline double toolbox_margin(double min_d, double min_abs_d, std::int64_t facets) {
    if (facets == 0) return 0.0;
    const double value = (min_d >= 0.0) ? min_d : -min_abs_d;
    return std::abs(value) < kZeroMargin ? 0.0 : value;
}

// Binomial coefficient as a double (subset counts overflow 32 bits quickly).
double binomial(int n, int k);

// threads <= 0 means every hardware thread.
int resolve_threads(int threads);

// Runs task(first_index, visitor) for first_index in [0, first_count) on `threads` threads and
// returns one visitor per first index (in index order) so that callers reduce deterministically.
template <class Visitor, class Task>
std::vector<Visitor> run_per_first_index(int first_count, const Visitor& proto, int threads,
                                         Task&& task) {
    std::vector<Visitor> visitors(std::max(first_count, 1), proto);
    std::atomic<int> counter{0};
    auto work = [&] {
        for (int i = counter++; i < first_count; i = counter++) task(i, visitors[i]);
    };
    threads = std::max(1, std::min(threads, first_count));
    cancel::run_on_threads(threads - 1, work);
    cancel::check();  // a cancelled enumeration returned early from its tasks
    return visitors;
}

// Number of distinct first indices of the (n-1)-subsets of M columns.
inline int first_index_count(const Matrix& generators) {
    return std::max(0,
                    static_cast<int>(generators.cols()) - static_cast<int>(generators.rows()) + 2);
}

// ---------------------------------------------------------------- hyperplane enumeration
//
// Many subsets of n-1 generators span the same hyperplane (the hover model's double integrators
// make most of them coincide), and every one gives the same facet distance. So the enumeration
// visits each hyperplane spanned by generators once, through its greedy basis: the subset
// s_1 < s_2 < ... < s_(n-1) in which each s_t is the lowest-numbered generator of the hyperplane
// outside span(s_1 .. s_(t-1)). A prefix is extended by j only if no generator l < j enters the
// span with j (such an l would have been chosen before j), which prunes every subtree that
// cannot be a greedy basis: the search visits each flat of the generators' matroid once instead of
// every independent subset (paper quadrotor, N = 20: about 10^5 flats instead of 3.2e9 subsets).
//
// Once n-2 columns are chosen their orthogonal complement is a plane; the generators not in their
// span project onto nonzero plane vectors, and those with parallel projections close the same
// hyperplane (normal perpendicular to them). Each parallel class whose lowest index is above the
// prefix gives one hyperplane, its leaf that lowest index. Working in projected coordinates turns
// each facet's support sum into a 2-D cross product per generator.

// One plane: generator l has plane coordinates (u[l], v[l]) ((0, 0) when l lies in the span of
// the prefix); extra vector e has (eu[e], ev[e]). Each leaves[i] closes one hyperplane whose
// normal is perpendicular to (u[leaf], v[leaf]). Generator l lies in that hyperplane when
// |normal . (u[l], v[l])| <= kRankTolerance * column_norms[l]. prefix holds the n-2 chosen
// indices.
struct FacetPlane {
    const double* u;
    const double* v;
    const double* eu;
    const double* ev;
    const double* column_norms;
    int n;
    int columns;
    int extras;
    const int* leaves;
    int leaf_count;
    const Subset* prefix;
};

// The canonical leaves of one plane: one per class of parallel nonzero projections, its lowest
// index, kept when it is above `after` (the last prefix index). order, angle and leaves are
// scratch buffers of size >= m.
inline int plane_leaves(const double* u, const double* v, const double* norms, const char* in_span,
                        int m, int after, std::vector<int>& order, std::vector<double>& angle,
                        std::vector<int>& leaves) {
    int count = 0;
    for (int l = 0; l < m; ++l)
        if (!in_span[l]) order[count++] = l;
    // Directions sorted by angle in [0, pi] (a line's two orientations folded together), through
    // a pseudo-angle increasing with it (no trigonometry): y / (x + y) for x >= 0, and
    // 2 - y / (y - x) for x < 0, in [0, 2].
    for (int i = 0; i < count; ++i) {
        const int l = order[i];
        double x = u[l], y = v[l];
        if (y < 0.0 || (y == 0.0 && x < 0.0)) {
            x = -x;
            y = -y;
        }
        angle[l] = x >= 0.0 ? y / (x + y) : 2.0 - y / (y - x);
    }
    std::sort(order.begin(), order.begin() + count,
              [&](int a, int b) { return angle[a] < angle[b] || (angle[a] == angle[b] && a < b); });
    auto parallel = [&](int rep, int l) {
        const double r = std::sqrt(u[rep] * u[rep] + v[rep] * v[rep]);
        return std::abs(u[rep] * v[l] - v[rep] * u[l]) / r <= kRankTolerance * norms[l];
    };
    // Classes of consecutive parallel directions; the last one joins the first when they are
    // parallel too (angles near 0 and near pi). leaves[c] holds class c's lowest index.
    int classes = 0;
    int first_rep = -1, last_rep = -1;
    for (int i = 0; i < count;) {
        const int rep = order[i];
        int lowest = rep;
        int t = i + 1;
        while (t < count && parallel(rep, order[t])) lowest = std::min(lowest, order[t++]);
        if (classes == 0) first_rep = rep;
        last_rep = rep;
        leaves[classes++] = lowest;
        i = t;
    }
    if (classes > 1 && parallel(first_rep, last_rep)) {
        leaves[0] = std::min(leaves[0], leaves[classes - 1]);
        --classes;
    }
    int kept = 0;
    for (int c = 0; c < classes; ++c)
        if (leaves[c] > after) leaves[kept++] = leaves[c];
    return kept;
}

// A visitor with a `nodes` member is told how many prefixes the search extended (its work, for
// the enumeration guard's estimate); others compile without the count.
template <class V, class = void>
struct counts_nodes : std::false_type {};
template <class V>
struct counts_nodes<V, std::void_t<decltype(std::declval<V&>().nodes)>> : std::true_type {};

// Calls visit(const FacetPlane&) for every plane (greedy prefix of n-2 columns of rank n-2) whose
// subsets' first index (the prefix's first entry, or the leaf itself when n == 2) lies in
// [first_begin, first_end), with the hyperplanes it closes. Needs n >= 2. `extras` (n x E) are
// projected alongside (for example, offsets).
template <class Visit>
void for_each_facet_plane(const Matrix& generators, const Matrix& extras, int first_begin,
                          int first_end, Visit&& visit) {
    using RowMatrix = Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>;
    const int n = static_cast<int>(generators.rows());
    const int m = static_cast<int>(generators.cols());
    const int e = static_cast<int>(extras.cols());
    if (n < 2 || n > kMaxDim) throw std::invalid_argument("zonotope dimension must be 2..16");
    if (extras.rows() != n) throw std::invalid_argument("extras: expected one row per dimension");
    if (m < n - 1) return;
    const Vector norms = generators.colwise().norm().transpose();
    const int depth_total = n - 2;  // prefix length

    // Per depth d: coordinates in the complement of the first d chosen columns ((n-d) rows), and
    // which columns lie in the span of those d columns.
    std::vector<RowMatrix> p(depth_total + 1), q(depth_total + 1);
    std::vector<std::vector<char>> in_span(depth_total + 1, std::vector<char>(m, 0));
    p[0] = generators;
    q[0] = extras;
    for (int l = 0; l < m; ++l) in_span[0][l] = !(norms(l) > 0.0);
    for (int d = 1; d <= depth_total; ++d) {
        p[d].resize(n - d, m);
        q[d].resize(n - d, e);
    }
    Eigen::RowVectorXd wp(m), wq(e), length(m);
    std::vector<int> order(m), leaves(m);
    std::vector<double> angle(m);
    Subset prefix{};
    auto plane = [&](int d, int after, int leaf_begin, int leaf_end) {
        int count = plane_leaves(p[d].row(0).data(), p[d].row(1).data(), norms.data(),
                                 in_span[d].data(), m, after, order, angle, leaves);
        int kept = 0;
        for (int c = 0; c < count; ++c)
            if (leaves[c] >= leaf_begin && leaves[c] < leaf_end) leaves[kept++] = leaves[c];
        if (kept == 0) return;
        FacetPlane pl{p[d].row(0).data(),
                      p[d].row(1).data(),
                      e > 0 ? q[d].row(0).data() : nullptr,
                      e > 0 ? q[d].row(1).data() : nullptr,
                      norms.data(),
                      n,
                      m,
                      e,
                      leaves.data(),
                      kept,
                      &prefix};
        visit(static_cast<const FacetPlane&>(pl));
    };
    if (depth_total == 0) {
        plane(0, -1, std::max(first_begin, 0), std::min(first_end, m));
        return;
    }
    std::array<int, kMaxDim> next{};
    next[0] = first_begin;
    int d = 0;
    std::int64_t nodes = 0;
    for (std::uint32_t tick = 1; d >= 0; ++tick) {
        if ((tick & 1023) == 0 && cancel::requested()) break;  // about every millisecond
        // Leave room for the rest of the prefix and at least one leaf.
        const int last_start = m - (depth_total - d) - 1;
        const int limit = (d == 0) ? std::min(first_end, last_start + 1) : last_start + 1;
        if (next[d] >= limit) {
            --d;
            continue;
        }
        const int j = next[d]++;
        if (in_span[d][j]) continue;  // in the span so far: every superset is rank deficient
        ++nodes;
        const int k = n - d;  // rows at this depth
        const auto a = p[d].col(j);
        const double an = a.norm();
        // Householder reflection H = I - s u u^T maps a onto a multiple of e1; rows 2.. of H x
        // are x's coordinates in the complement of the chosen columns plus j.
        std::array<double, kMaxDim> u{};
        for (int r = 0; r < k; ++r) u[r] = a(r);
        u[0] += (u[0] >= 0 ? an : -an);
        double u2 = 0.0;
        for (int r = 0; r < k; ++r) u2 += u[r] * u[r];
        const double s = 2.0 / u2;
        wp.setZero();
        for (int r = 0; r < k; ++r) wp += u[r] * p[d].row(r);
        length.setZero();
        for (int r = 0; r < k - 1; ++r) {
            p[d + 1].row(r) = p[d].row(r + 1) - (s * u[r + 1]) * wp;
            length += p[d + 1].row(r).cwiseAbs2();
        }
        // Greedy basis: a generator below j that enters the span with j would precede j.
        bool greedy = true;
        const std::vector<char>& before = in_span[d];
        std::vector<char>& after = in_span[d + 1];
        for (int l = 0; l < m; ++l) {
            const bool inside = before[l] || !(std::sqrt(length(l)) > kRankTolerance * norms(l));
            after[l] = inside;
            if (inside && !before[l] && l < j) greedy = false;
        }
        after[j] = 1;
        if (!greedy) continue;
        if (e > 0) {
            wq.setZero();
            for (int r = 0; r < k; ++r) wq += u[r] * q[d].row(r);
            for (int r = 0; r < k - 1; ++r)
                q[d + 1].row(r) = q[d].row(r + 1) - (s * u[r + 1]) * wq;
        }
        prefix[d] = j;
        if (d + 1 == depth_total) {
            plane(d + 1, j, j + 1, m);
        } else {
            next[d + 1] = j + 1;
            ++d;
        }
    }
    if constexpr (counts_nodes<std::decay_t<Visit>>::value) visit.nodes += nodes;
}

// for_each_facet_plane on `threads` threads, one task per first index, one visitor per task.
template <class Visitor>
std::vector<Visitor> enumerate_facet_planes(const Matrix& generators, const Matrix& extras,
                                            const Visitor& proto, int threads) {
    return run_per_first_index(
        first_index_count(generators), proto, threads, [&](int i, Visitor& v) {
            for_each_facet_plane(generators, extras, i, i + 1, v);
        });
}

// The margin accumulator of the plane-wise enumeration: extras column 0 is the offset c - p.
// Per leaf j, with a = (u_j, v_j): d_S = (sum_l |a x p_l| - |a x o|) / |a|.
struct PlaneMarginAccumulator {
    double min_d = std::numeric_limits<double>::infinity();
    double min_abs_d = std::numeric_limits<double>::infinity();
    std::int64_t facets = 0;

    void operator()(const FacetPlane& pl) {
        const double* u = pl.u;
        const double* v = pl.v;
        const double ou = pl.eu[0], ov = pl.ev[0];
        const int m = pl.columns;
        for (int c = 0; c < pl.leaf_count; ++c) {
            const int j = pl.leaves[c];
            const double au = u[j], av = v[j];
            const double r = std::sqrt(au * au + av * av);
            // Four partial sums so that the compiler can vectorise without reassociating.
            double s0 = 0.0, s1 = 0.0, s2 = 0.0, s3 = 0.0;
            int l = 0;
            for (; l + 4 <= m; l += 4) {
                s0 += std::abs(au * v[l] - av * u[l]);
                s1 += std::abs(au * v[l + 1] - av * u[l + 1]);
                s2 += std::abs(au * v[l + 2] - av * u[l + 2]);
                s3 += std::abs(au * v[l + 3] - av * u[l + 3]);
            }
            for (; l < m; ++l) s0 += std::abs(au * v[l] - av * u[l]);
            const double d = ((s0 + s1) + (s2 + s3) - std::abs(au * ov - av * ou)) / r;
            min_d = std::min(min_d, d);
            min_abs_d = std::min(min_abs_d, std::abs(d));
            ++facets;
        }
    }
    void merge(const PlaneMarginAccumulator& other) {
        min_d = std::min(min_d, other.min_d);
        min_abs_d = std::min(min_abs_d, other.min_abs_d);
        facets += other.facets;
    }
    double toolbox_margin() const { return quadcap::toolbox_margin(min_d, min_abs_d, facets); }
};

// Margin of point p in the zonotope with centre c and generators (columns), toolbox convention.
// threads <= 0 uses every hardware thread.
double zonotope_margin(const Matrix& generators, const Vector& centre, const Vector& point,
                       int threads = 1);

}  // namespace quadcap
