// Facet tables: exact margins under rotor damage in microseconds (SPEC 4.4).
//
// Rotor health k_i in [0, 1] scales rotor i's generators (and its share of the centre). Scaling by
// k_i > 0 changes no facet normal, so for every full-rank subset S at k = 1 the table stores
//   W_(S,i) = sum_{j of rotor i} |xi_S . g_j|,  a_(S,i) = xi_S . c_i,  b_S = xi_S . c_0,
// and d_S(k) = W_S . k - |a_S . k + b_S| is S's facet distance at health k. A subset is full rank
// at k exactly when none of its generators belongs to a rotor with k_i = 0, so each row also
// keeps the rotor masks of its subsets. margin(k) applies the toolbox convention (SPEC 4.2) to
// the rows that are full rank at k: it is the direct recomputation's value (acai or
// recovery_degree with B_f diag(k)) for every k in [0, 1]^m, zeros and outside points included.
//
// Rows whose (W, a, b) agree to within 1e-12 of the table's scale (b and a up to a common sign)
// give the same d_S(k) for every k and are stored once; for structured airframes this is most of
// them (paper quadrotor, N = 5: 20,000 full-rank subsets, 20 distinct rows).
//
// clipped_margin(k) = max(margin(k), 0) (the paper's rho >= 0) comes from a smaller, pruned set.
// Ignoring the masks, m(k) = min over all rows of d_S(k) equals the direct margin wherever that
// is > 0 (a row whose subset turned degenerate still gives a supporting direction, which can only
// over-estimate the distance to the boundary) and is <= 0 elsewhere (SPEC 4.4). m(k) is the
// minimum of 2 x rows affine pieces W.k -/+ (a.k + b). Pruning, exact for max(m, 0):
// 1. bounds: m(k) > 0 needs every piece > 0, which bounds each k_i over the box (propagated to
//    a fixed point); outside the bounds the clipped margin is 0 without evaluating anything;
// 2. dominance: a piece that is >= another kept piece everywhere in the bounded box can never be
//    the minimum there, and is dropped.
#pragma once

#include <array>
#include <cstdint>
#include <vector>

#include "quadcap/zonotope.hpp"

namespace quadcap {

constexpr int kMaxRotors = 16;
constexpr std::int64_t kDefaultMaxRows = 4000000;

class FacetTable {
public:
    // Recovery-region table (SPEC 4.3): x' = A x + B (B_f diag(k) f - G) on N steps of T/N.
    FacetTable(const Matrix& a, const Matrix& b, const Matrix& bf, const Vector& f_min,
               const Vector& f_max, const Vector& g, double t, int steps, int threads = 0,
               std::int64_t max_rows = kDefaultMaxRows);
    // ACAI table (SPEC 4.2): the point G in Omega = {B_f diag(k) f : f_min <= f <= f_max}.
    FacetTable(const Matrix& bf, const Vector& f_min, const Vector& f_max, const Vector& g);
    // Any zonotope whose generator j belongs to rotor rotor_of[j]; the margin is taken of the
    // point p with c(k) - p = offset_fixed + centre_per_rotor * k.
    FacetTable(const Matrix& generators, const std::vector<int>& rotor_of,
               const Matrix& centre_per_rotor, const Vector& offset_fixed, int threads = 0,
               std::int64_t max_rows = kDefaultMaxRows);

    // Toolbox-convention margin at health k (m entries in [0, 1]); no heap allocation.
    double margin(const Eigen::Ref<const Vector>& k) const;
    // margin for each row of k (cases x m).
    Vector margins(const Eigen::Ref<const Matrix>& k) const;
    // max(margin(k), 0) from the pruned pieces; no heap allocation.
    double clipped_margin(const Eigen::Ref<const Vector>& k) const;
    Vector clipped_margins(const Eigen::Ref<const Matrix>& k) const;

    int rotors() const { return rotors_; }
    int dimension() const { return dimension_; }
    // Distinct rows kept (after merging identical ones).
    std::int64_t size() const { return rows_; }
    // C(M, n-1): every subset of n-1 generators.
    double subsets() const { return subsets_; }
    // Subsets of full rank at k = 1 (rows before merging).
    std::int64_t full_rank_subsets() const { return full_rank_; }
    // Affine pieces kept for clipped_margin, and the health box outside which it is 0.
    std::int64_t pieces() const { return pieces_; }
    Vector health_low() const { return Eigen::Map<const Vector>(low_.data(), rotors_); }
    Vector health_high() const { return Eigen::Map<const Vector>(high_.data(), rotors_); }
    // Row data as matrices (size() x m, size() x m, size()).
    Matrix weights() const;
    Matrix centre_weights() const;
    Vector centre_offsets() const;

private:
    void build(const Matrix& generators, const std::vector<int>& rotor_of,
               const Matrix& centre_per_rotor, const Vector& offset_fixed, int threads,
               std::int64_t max_rows);
    bool row_full_rank(std::size_t row, std::uint32_t zero_mask) const;
    void prune();
    void check_health(const Eigen::Ref<const Vector>& k) const;
    // evaluate(k.row(i)) for every row of k.
    Vector per_row(const Eigen::Ref<const Matrix>& k,
                   double (FacetTable::*evaluate)(const Eigen::Ref<const Vector>&) const) const;

    int rotors_ = 0;
    std::int64_t rows_ = 0;
    int dimension_ = 0;
    double subsets_ = 0.0;
    std::int64_t full_rank_ = 0;
    std::vector<double> data_;  // per row: W (m), a (m), b; stride 2m + 1
    // Per row: masks_[offsets_[r] .. offsets_[r+1]) are the minimal rotor masks of its subsets.
    std::vector<std::uint32_t> offsets_;
    std::vector<std::uint32_t> masks_;
    // Pruned affine pieces w.k + c, stride m + 1, and the box [low_, high_] of positive margins.
    std::int64_t pieces_ = 0;
    bool positive_possible_ = false;
    std::vector<double> piece_data_;
    std::array<double, kMaxRotors> low_{};
    std::array<double, kMaxRotors> high_{};
};

}  // namespace quadcap
