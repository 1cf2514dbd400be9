#include "quadcap/smoother.hpp"

#include "quadcap/cancel.hpp"

#include <cmath>
#include <cstdint>

#ifdef __linux__
#include <sys/mman.h>
#endif

namespace quadcap {

namespace {

// M := M P_p^-1 = M L^-T L^-1 for P_p = L L^T (L lower): two triangular solves from the right,
// each a sweep of column updates, which the column-major 12 x 12 matrices vectorise.
void solve_from_right(const Covariance& l, Covariance& m) {
    for (int j = 0; j < 12; ++j) {  // W L^T = M, from the first column
        for (int k = 0; k < j; ++k) m.col(j) -= l(j, k) * m.col(k);
        m.col(j) /= l(j, j);
    }
    for (int j = 11; j >= 0; --j) {  // C L = W, from the last
        for (int k = j + 1; k < 12; ++k) m.col(j) -= l(k, j) * m.col(k);
        m.col(j) /= l(j, j);
    }
}

// The lower Cholesky factor L of a symmetric positive definite P (P = L L^T), column by column
// over whole columns: the entries above the diagonal are left as they fall, and only the lower
// triangle of P and of L is read.
void cholesky(const Covariance& a, Covariance& l) {
    for (int j = 0; j < 12; ++j) {
        l.col(j) = a.col(j);
        for (int k = 0; k < j; ++k) l.col(j) -= l(j, k) * l.col(k);
        l.col(j) /= std::sqrt(l(j, j));
    }
}

}  // namespace

void reserve_records(std::vector<FilterRecord>& records, std::size_t n) {
    records.reserve(n);
#if defined(__linux__) && defined(MADV_HUGEPAGE)
    // The whole 2 MB pages inside the room (a large allocation is page-aligned, not 2 MB-aligned);
    // advice only: where it is refused, the pages are the usual 4 kB ones.
    constexpr std::uintptr_t huge = std::uintptr_t{1} << 21;
    const auto begin = reinterpret_cast<std::uintptr_t>(records.data());
    const std::uintptr_t first = (begin + huge - 1) & ~(huge - 1);
    const std::uintptr_t last = (begin + records.capacity() * sizeof(FilterRecord)) & ~(huge - 1);
    if (last > first) madvise(reinterpret_cast<void*>(first), last - first, MADV_HUGEPAGE);
#endif
}

std::vector<SmoothedStep> smooth(const FaultEkf& model, const std::vector<FilterRecord>& records) {
    const std::ptrdiff_t n = static_cast<std::ptrdiff_t>(records.size());
    std::vector<SmoothedStep> out(records.size());
    if (n == 0) return out;
    Augmented x = records.back().estimate, x_prior;  // X_i+1|N
    Covariance p = records.back().covariance;        // P_i+1|N
    Covariance p_prior, fp, gain, t, factor;
    out.back() = {x, p.bottomRightCorner<4, 4>()};
    for (std::ptrdiff_t i = n - 2; i >= 0; --i) {
        if (((n - 2 - i) & 1023) == 1023) cancel::check();
        const FilterRecord& r = records[static_cast<std::size_t>(i)];
        // C = P_i|i F^T P_p^-1 = (F P_i|i)^T P_p^-1; F P_i|i comes with the prior.
        model.prior(r.estimate, r.covariance, r.command, r.fault_walk, r.drift, x_prior, p_prior, &fp);
        cholesky(p_prior, factor);
        gain = fp.transpose();
        solve_from_right(factor, gain);
        x = r.estimate + gain * (x - x_prior);
        // P_i|N = P_i|i + C (P_i+1|N - P_p) C^T: t = C (P_i+1|N - P_p), then t C^T added column
        // by column, (t C^T).col(j) = sum_k C(j, k) t.col(k); symmetric, so the lower triangle
        // is mirrored (dropping the products' own rounding asymmetry). The lazy product works
        // coefficient-wise: at 12 x 12, the general product's packing of its operands costs more.
        t.noalias() = gain.lazyProduct(p - p_prior);
        p = r.covariance;
        for (int j = 0; j < 12; ++j)
            for (int k = 0; k < 12; ++k) p.col(j) += gain(j, k) * t.col(k);
        p = p.selfadjointView<Eigen::Lower>();
        out[static_cast<std::size_t>(i)] = {x, p.bottomRightCorner<4, 4>()};
    }
    return out;
}

}  // namespace quadcap
