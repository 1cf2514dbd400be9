// Zonotopes {c + sum_j t_j g_j : |t_j| <= 1} and the margin of a point inside one.
//
// Every facet of a full-dimensional zonotope in R^n is spanned by n-1 of its generators, so the
// margin (distance of an interior point to the boundary, SPEC 4.2) is a minimum over the subsets
// of n-1 generators whose rank is n-1. This header enumerates those subsets depth first, keeping
// an orthonormal basis of the orthogonal complement of the columns chosen so far; a column that
// falls into the span of its predecessors cuts off its whole subtree (every superset is rank
// deficient), which is the exact pruning of SPEC 4.2's rank check.
#pragma once

#include <Eigen/Dense>

#include <algorithm>
#include <array>
#include <atomic>
#include <cmath>
#include <cstdint>
#include <limits>
#include <stdexcept>
#include <string>
#include <thread>
#include <vector>

namespace quadcap {

using Matrix = Eigen::MatrixXd;
using Vector = Eigen::VectorXd;

// State dimensions stay small (<= 16): the enumeration keeps its bases on the stack.
constexpr int kMaxDim = 16;
using SmallMatrix = Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, 0, kMaxDim, kMaxDim>;
using SmallVector = Eigen::Matrix<double, Eigen::Dynamic, 1, 0, kMaxDim, 1>;
using Subset = std::array<int, kMaxDim>;

// A subset's projected column counts as independent when it keeps this fraction of its length.
constexpr double kRankTolerance = 1e-10;
// Margins smaller than this in magnitude are reported as 0 (the published toolbox's threshold).
constexpr double kZeroMargin = 1e-10;

// Binomial coefficient as a double (subset counts overflow 32 bits quickly).
double binomial(int n, int k);

// Calls visit(normal, subset) for every subset of n-1 columns of `generators` (n x M) whose rank
// is n-1, where normal is a unit vector orthogonal to those columns and subset holds their
// indices in increasing order (its first n-1 entries). Subsets are visited in lexicographic order of their indices, and
// only those whose first index lies in [first_begin, first_end).
template <class Visit>
void for_each_facet_normal(const Matrix& generators, int first_begin, int first_end,
                           Visit&& visit) {
    const int n = static_cast<int>(generators.rows());
    const int m = static_cast<int>(generators.cols());
    if (n < 1 || n > kMaxDim) throw std::invalid_argument("zonotope dimension must be 1..16");
    const int depth_total = n - 1;
    if (m < depth_total) return;

    std::array<SmallMatrix, kMaxDim> basis;  // basis[d]: complement after d columns, n x (n-d)
    basis[0] = SmallMatrix::Identity(n, n);
    Subset subset{};

    // Iterative depth-first search: at depth d try columns subset[d] = next[d], next[d]+1, ...
    std::array<int, kMaxDim> next{};
    int d = 0;
    if (depth_total == 0) {
        if (first_begin <= 0 && 0 < first_end) visit(basis[0].col(0), subset);
        return;
    }
    next[0] = first_begin;
    while (d >= 0) {
        const int last_start = m - (depth_total - d);  // leave room for the remaining columns
        const int limit = (d == 0) ? std::min(first_end, last_start + 1) : last_start + 1;
        if (next[d] >= limit) {
            --d;
            continue;
        }
        const int j = next[d]++;
        const SmallMatrix& c = basis[d];
        const SmallVector a = c.transpose() * generators.col(j);
        const double an = a.norm();
        if (!(an > kRankTolerance * generators.col(j).norm())) continue;  // in the span: prune  // column in the span so far: prune
        // Householder reflection mapping a onto a multiple of e1; its other columns span the
        // complement of a, so c * H[:, 1:] spans the complement of the chosen columns plus j.
        SmallVector u = a;
        u(0) += (a(0) >= 0 ? an : -an);
        const SmallVector cu = c * u;
        const double scale = 2.0 / u.squaredNorm();
        const int k = static_cast<int>(c.cols());
        basis[d + 1] = c.rightCols(k - 1) - scale * cu * u.tail(k - 1).transpose();
        subset[d] = j;
        if (d + 1 == depth_total) {
            visit(basis[d + 1].col(0), subset);
        } else {
            next[d + 1] = j + 1;
            ++d;
        }
    }
}

// Runs for_each_facet_normal on `threads` threads, one task per first index, and returns one
// visitor per first index (in index order) so that callers reduce deterministically.
template <class Visitor>
std::vector<Visitor> enumerate_facet_normals(const Matrix& generators, const Visitor& proto,
                                             int threads) {
    const int first_count =
        std::max(0, static_cast<int>(generators.cols()) - static_cast<int>(generators.rows()) + 2);
    std::vector<Visitor> visitors(std::max(first_count, 1), proto);
    std::atomic<int> counter{0};
    auto work = [&] {
        for (int i = counter++; i < first_count; i = counter++) {
            Visitor& v = visitors[i];
            for_each_facet_normal(generators, i, i + 1,
                                  [&v](const auto& xi, const Subset& s) { v(xi, s); });
        }
    };
    if (generators.rows() == 1) {  // a single, empty subset
        auto& v = visitors[0];
        for_each_facet_normal(generators, 0, 1,
                              [&v](const auto& xi, const Subset& s) { v(xi, s); });
        return visitors;
    }
    threads = std::max(1, std::min(threads, first_count));
    if (threads == 1) {
        work();
    } else {
        std::vector<std::thread> pool;
        for (int t = 0; t < threads; ++t) pool.emplace_back(work);
        for (auto& t : pool) t.join();
    }
    return visitors;
}

// The two numbers a facet enumeration yields for a point p and zonotope (c, generators):
// the least d_S and the least |d_S|, with d_S = sum_j |xi_S . g_j| - |xi_S . (c - p)|.
struct MarginAccumulator {
    const Matrix* generators = nullptr;  // n x M
    Vector offset;                       // c - p
    double min_d = std::numeric_limits<double>::infinity();
    double min_abs_d = std::numeric_limits<double>::infinity();
    std::int64_t facets = 0;

    template <class Normal>
    void operator()(const Normal& xi, const Subset&) {
        const double support = (generators->transpose().lazyProduct(xi)).cwiseAbs().sum();
        const double d = support - std::abs(xi.dot(offset));
        min_d = std::min(min_d, d);
        min_abs_d = std::min(min_abs_d, std::abs(d));
        ++facets;
    }
    void merge(const MarginAccumulator& other) {
        min_d = std::min(min_d, other.min_d);
        min_abs_d = std::min(min_abs_d, other.min_abs_d);
        facets += other.facets;
    }
    // The published toolbox's convention: min d_S inside, -min |d_S| outside, 0 near the boundary
    // and 0 when the zonotope has no interior (no subset of full rank).
    double toolbox_margin() const {
        if (facets == 0) return 0.0;
        const double value = (min_d >= 0.0) ? min_d : -min_abs_d;
        return std::abs(value) < kZeroMargin ? 0.0 : value;
    }
};

// Margin of point p in the zonotope with centre c and generators (columns), toolbox convention.
double zonotope_margin(const Matrix& generators, const Vector& centre, const Vector& point,
                       int threads = 1);

}  // namespace quadcap
