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
        model.prior(r.estimate, r.covariance, r.command, r.fault_walk, x_prior, p_prior);
        const Covariance f = model.transition(r.estimate, r.command);
        // C^T = P_p^-1 F P_i|i (P_p and P_i|i symmetric).
        Covariance gain_t;
        gain_t.noalias() = f * r.covariance;
        Eigen::LLT<Covariance> llt(p_prior);
        llt.solveInPlace(gain_t);
        const Covariance gain = gain_t.transpose();
        r.estimate.noalias() += gain * (next.estimate - x_prior);
        Covariance t;
        t.noalias() = gain * (next.covariance - p_prior);
        Covariance p = r.covariance;
        p.noalias() += t * gain_t;
        r.covariance = 0.5 * (p + p.transpose());
    }
}

}  // namespace quadcap
