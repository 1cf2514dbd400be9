#include "quadcap/smoother.hpp"

#include "quadcap/cancel.hpp"

namespace quadcap {

void smooth(const FaultEkf& model, std::vector<FilterRecord>& records) {
    const std::ptrdiff_t n = static_cast<std::ptrdiff_t>(records.size());
    Augmented x_prior;
    Covariance p_prior;
    for (std::ptrdiff_t i = n - 2; i >= 0; --i) {
        if (((n - 2 - i) & 1023) == 1023) cancel::check();
        FilterRecord& r = records[static_cast<std::size_t>(i)];
        const FilterRecord& next = records[static_cast<std::size_t>(i + 1)];
        // C^T = P_p^-1 F P_i|i (P_p and P_i|i symmetric); F P_i|i comes with the prior.
        Covariance gain_t;
        model.prior(r.estimate, r.covariance, r.command, r.fault_walk, x_prior, p_prior, &gain_t);
        Eigen::LLT<Covariance> llt(p_prior);
        llt.solveInPlace(gain_t);
        r.estimate.noalias() += gain_t.transpose() * (next.estimate - x_prior);
        Covariance t;
        t.noalias() = gain_t.transpose() * (next.covariance - p_prior);
        // P_i|N = P_i|i + C (P_i+1|N - P_p) C^T: symmetric, so one triangle is formed and
        // mirrored (the product's own rounding asymmetry is dropped, as the symmetrising did).
        r.covariance.triangularView<Eigen::Lower>() += t * gain_t;
        const Covariance p = r.covariance.selfadjointView<Eigen::Lower>();
        r.covariance = p;
    }
}

}  // namespace quadcap
