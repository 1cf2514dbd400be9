#include "quadcap/smoother.hpp"

#include "quadcap/cancel.hpp"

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

}  // namespace

std::vector<SmoothedStep> smooth(const FaultEkf& model, const std::vector<FilterRecord>& records) {
    const std::ptrdiff_t n = static_cast<std::ptrdiff_t>(records.size());
    std::vector<SmoothedStep> out(records.size());
    if (n == 0) return out;
    Augmented x = records.back().estimate, x_prior;  // X_i+1|N
    Covariance p = records.back().covariance;        // P_i+1|N
    Covariance p_prior, fp, gain, t;
    out.back() = {x, p.bottomRightCorner<4, 4>()};
    for (std::ptrdiff_t i = n - 2; i >= 0; --i) {
        if (((n - 2 - i) & 1023) == 1023) cancel::check();
        const FilterRecord& r = records[static_cast<std::size_t>(i)];
        // C = P_i|i F^T P_p^-1 = (F P_i|i)^T P_p^-1; F P_i|i comes with the prior.
        model.prior(r.estimate, r.covariance, r.command, r.fault_walk, r.drift, x_prior, p_prior, &fp);
        const Eigen::LLT<Covariance> llt(p_prior);
        gain = fp.transpose();
        solve_from_right(llt.matrixLLT(), gain);
        x = r.estimate + gain * (x - x_prior);
        // P_i|N = P_i|i + C (P_i+1|N - P_p) C^T: t = C (P_i+1|N - P_p), then t C^T added column
        // by column, (t C^T).col(j) = sum_k C(j, k) t.col(k); symmetric, so the lower triangle
        // is mirrored (dropping the products' own rounding asymmetry).
        t.noalias() = gain * (p - p_prior);
        p = r.covariance;
        for (int j = 0; j < 12; ++j)
            for (int k = 0; k < 12; ++k) p.col(j) += gain(j, k) * t.col(k);
        p = p.selfadjointView<Eigen::Lower>();
        out[static_cast<std::size_t>(i)] = {x, p.bottomRightCorner<4, 4>()};
    }
    return out;
}

}  // namespace quadcap
