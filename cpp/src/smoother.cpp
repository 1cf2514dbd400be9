#include "quadcap/smoother.hpp"

#include "quadcap/cancel.hpp"
#include "columns.hpp"

#include <cmath>
#include <cstdint>

#ifdef __linux__
#include <sys/mman.h>
#endif

namespace quadcap {

namespace {

using columns::kN;

// One step back (smoother.hpp), from the prior of step i+1 (x_p, P_p), P_i|i F^T and record i's
// X_i|i, P_i|i; x and p (column-major) hold X_i+1|N and P_i+1|N on entry, X_i|N and P_i|N on
// return:
//   L, the lower Cholesky factor of P_p, column by column, each column scaled by one
//     reciprocal of its diagonal (a division costs several multiplications);
//   C = P_i|i F^T P_p^-1 = P_i|i F^T L^-T L^-1: two sweeps of column updates, from the
//     first column and from the last;
//   X_i|N = X_i|i + C (X_i+1|N - x_p), t = C (P_i+1|N - P_p), and P_i|N = P_i|i + t C^T,
//     column j being sum_k C(j, k) t.col(k), symmetric: the lower triangle is mirrored
//     (dropping the products' own rounding asymmetry).
template <int W>
__attribute__((always_inline)) inline void backward_step(const double* p_prior, const double* pft,
                                                       const double* x_filtered,
                                                       const double* p_filtered,
                                                       const double* x_prior, double* x,
                                                       double* p) {
    using V = columns::Columns<W>;
    typename V::Column l[kN], c[kN], t[kN];
    double inverse[kN];
#pragma GCC unroll 12
    for (int j = 0; j < kN; ++j) {
        l[j] = V::load(p_prior + j * kN);
    #pragma GCC unroll 12
        for (int k = 0; k < j; ++k) V::add(l[j], -V::at(l[k], j), l[k]);
        inverse[j] = 1.0 / std::sqrt(V::at(l[j], j));
        V::scale(l[j], inverse[j]);
    }
#pragma GCC unroll 12
    for (int j = 0; j < kN; ++j) {  // W L^T = P F^T, from the first column
        c[j] = V::load(pft + j * kN);
    #pragma GCC unroll 12
        for (int k = 0; k < j; ++k) V::add(c[j], -V::at(l[k], j), c[k]);
        V::scale(c[j], inverse[j]);
    }
#pragma GCC unroll 12
    for (int j = kN - 1; j >= 0; --j) {  // C L = W, from the last
    #pragma GCC unroll 12
        for (int k = j + 1; k < kN; ++k) V::add(c[j], -V::at(l[j], k), c[k]);
        V::scale(c[j], inverse[j]);
    }
    typename V::Column smoothed = V::load(x_filtered);
#pragma GCC unroll 12
    for (int k = 0; k < kN; ++k) V::add(smoothed, x[k] - x_prior[k], c[k]);
    V::store(smoothed, x);
#pragma GCC unroll 12
    for (int j = 0; j < kN; ++j) {
        t[j] = typename V::Column{};
    #pragma GCC unroll 12
        for (int k = 0; k < kN; ++k) V::add(t[j], p[j * kN + k] - p_prior[j * kN + k], c[k]);
    }
#pragma GCC unroll 12
    for (int j = 0; j < kN; ++j) {
        typename V::Column pj = V::load(p_filtered + j * kN);
    #pragma GCC unroll 12
        for (int k = 0; k < kN; ++k) V::add(pj, V::at(c[k], j), t[k]);
        V::store(pj, p + j * kN);
    }
#pragma GCC unroll 12
    for (int j = 1; j < kN; ++j)
        for (int i = 0; i < j; ++i) p[j * kN + i] = p[i * kN + j];
}

using BackwardStep = void (*)(const double*, const double*, const double*, const double*,
                              const double*, double*, double*);

void baseline_step(const double* p_prior, const double* pft, const double* x_filtered,
                   const double* p_filtered, const double* x_prior, double* x, double* p) {
    backward_step<2>(p_prior, pft, x_filtered, p_filtered, x_prior, x, p);
}

QUADCAP_AVX2 void avx2_step(const double* p_prior, const double* pft, const double* x_filtered,
                            const double* p_filtered, const double* x_prior, double* x,
                            double* p) {
    backward_step<4>(p_prior, pft, x_filtered, p_filtered, x_prior, x, p);
}

const BackwardStep kBackwardStep = columns::avx2() ? avx2_step : baseline_step;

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
    Covariance p_prior, pft;
    out.back() = {x, p.bottomRightCorner<4, 4>()};
    for (std::ptrdiff_t i = n - 2; i >= 0; --i) {
        if (((n - 2 - i) & 1023) == 1023) cancel::check();
        const FilterRecord& r = records[static_cast<std::size_t>(i)];
        model.prior(r.estimate, r.covariance, r.command, r.fault_walk, r.drift, x_prior, p_prior, &pft);
        kBackwardStep(p_prior.data(), pft.data(), r.estimate.data(), r.covariance.data(),
                      x_prior.data(), x.data(), p.data());
        out[static_cast<std::size_t>(i)] = {x, p.bottomRightCorner<4, 4>()};
    }
    return out;
}

}  // namespace quadcap
