// Facet tables: exact margins under rotor damage in microseconds (docs/method.md §4.4).
//
// Rotor health k_i in [0, 1] scales rotor i's generators (and its share of the centre). Scaling by
// k_i > 0 changes no facet normal, so for every hyperplane H spanned by generators at k = 1 (one
// row each, found once through its greedy basis, zonotope.hpp) the table stores
//   W_(H,i) = sum_{j of rotor i} |xi_H . g_j|,  a_(H,i) = xi_H . c_i,  b_H = xi_H . c_0,
// and d_H(k) = W_H . k - |a_H . k + b_H| is H's facet distance at health k. H stays a facet at k
// exactly when the generators of H from live rotors (k_i > 0) still span it, so each row keeps the
// set F_H of generators lying in H and the rotors they belong to; the rank test runs only for
// rows touched by a dead rotor. margin(k) applies the toolbox convention (docs/method.md §4.2) to
// the rows
// that are facets at k: it is the direct recomputation's value (acai or recovery_degree with
// B_f diag(k)) for every k in [0, 1]^m, zeros and outside points included.
//
// clipped_margin(k) = max(margin(k), 0) (the paper's rho >= 0) comes from a smaller, pruned set.
// Ignoring dead rotors, m(k) = min over all rows of d_H(k) equals the direct margin wherever that
// is > 0 (a row that is no facet at k still gives a supporting direction, which can only
// over-estimate the distance to the boundary) and is <= 0 elsewhere (docs/method.md §4.4). m(k) is
// the
// minimum of 2 x rows affine pieces W.k -/+ (a.k + b). Pruning, exact for max(m, 0):
// 1. bounds: m(k) > 0 needs every piece > 0, which bounds each k_i over the box (propagated to
//    a fixed point); outside the bounds the clipped margin is 0 without evaluating anything;
// 2. dominance: a piece that is >= another kept piece everywhere in the bounded box can never be
//    the minimum there, and is dropped.
//
// CertifiedMargin (below) evaluates margin(k) along a path of k (the 1 kHz loop's k_hat) from a
// few rows per call, with a Lipschitz certificate that makes every value exact.
#pragma once

#include <array>
#include <cstdint>
#include <memory>
#include <utility>
#include <vector>

#include "quadcap/rotor_limit.hpp"
#include "quadcap/zonotope.hpp"

namespace quadcap {

constexpr std::int64_t kDefaultMaxRows = 4000000;

// Where a table build's time went (wall seconds) and the work of each phase; the enumeration
// guard (python/quadcap/recovery.py) calibrates its estimate of larger builds on these.
struct FacetTableBuild {
    double zonotope = 0.0;     // the generators (matrix exponential), before the enumeration
    double enumeration = 0.0;  // planes visited and rows collected, on the build's threads
    double bounds = 0.0;       // pruning step 1, per-rotor health bounds (one thread)
    double candidates = 0.0;   // step 2: minima at the box's corners and samples, their dominance
    double pairwise = 0.0;     // step 2: survivors against each other
    std::int64_t nodes = 0;    // prefixes of generators the search extended
    std::int64_t planes = 0;   // planes that closed at least one hyperplane
    int sweeps = 0;            // sweeps of the bounds' propagation
    std::int64_t survivors = -1;  // pieces left after the candidates' dominance (-1: not run)
};

class FacetTable {
public:
    // Recovery-region table (docs/method.md §4.3): x' = A x + B (B_f diag(k) f - G) on N steps of
    // T/N.
    FacetTable(const Matrix& a, const Matrix& b, const Matrix& bf, const Vector& f_min,
               const Vector& f_max, const Vector& g, double t, int steps, int threads = 0,
               std::int64_t max_rows = kDefaultMaxRows);
    // ACAI table (docs/method.md §4.2): the point G in Omega = {B_f diag(k) f : f_min <= f <=
    // f_max}.
    FacetTable(const Matrix& bf, const Vector& f_min, const Vector& f_max, const Vector& g);
    // Any zonotope whose generator j belongs to rotor rotor_of[j]; the margin is taken of the
    // point p with c(k) - p = offset_fixed + centre_per_rotor * k.
    FacetTable(const Matrix& generators, const std::vector<int>& rotor_of,
               const Matrix& centre_per_rotor, const Vector& offset_fixed, int threads = 0,
               std::int64_t max_rows = kDefaultMaxRows);

    // Toolbox-convention margin at health k (m entries in [0, 1]); allocates only when a rotor is
    // dead (k_i = 0) and rows touched by it need the rank test.
    double margin(const Eigen::Ref<const Vector>& k) const;
    // margin for each row of k (cases x m).
    Vector margins(const Eigen::Ref<const Matrix>& k) const;
    // max(margin(k), 0) from the pruned pieces; no heap allocation.
    double clipped_margin(const Eigen::Ref<const Vector>& k) const;
    Vector clipped_margins(const Eigen::Ref<const Matrix>& k) const;

    int rotors() const { return rotors_; }
    int dimension() const { return dimension_; }
    // Rows: the hyperplanes spanned by generators at k = 1.
    std::int64_t size() const { return rows_; }
    // C(M, n-1): every subset of n-1 generators.
    double subsets() const { return subsets_; }
    // Affine pieces kept for clipped_margin, and the health box outside which it is 0.
    std::int64_t pieces() const { return pieces_; }
    Vector health_low() const { return Eigen::Map<const Vector>(low_.data(), rotors_); }
    Vector health_high() const { return Eigen::Map<const Vector>(high_.data(), rotors_); }
    const FacetTableBuild& build_profile() const { return profile_; }
    // Row data as matrices (size() x m, size() x m, size()).
    Matrix weights() const;
    Matrix centre_weights() const;
    Vector centre_offsets() const;

    // Row-level access for evaluators (CertifiedMargin). k points to m health values.
    const double* row(std::int64_t r) const { return &data_[r * (2 * rotors_ + 1)]; }
    // d_H(k) of one row.
    double row_distance(std::int64_t row, const double* k) const {
        const int m = rotors_;
        const double* r = &data_[row * (2 * m + 1)];
        double support = 0.0, centre = r[2 * m];
        for (int i = 0; i < m; ++i) {
            support += r[i] * k[i];
            centre += r[m + i] * k[i];
        }
        return support - std::abs(centre);
    }
    // Whether row is a facet when the rotors in dead_mask (bit i: k_i = 0) are dead.
    bool row_is_facet(std::int64_t row, std::uint32_t dead_mask) const {
        return (row_rotors_[row] & dead_mask) == 0 || rank_survives(row, dead_mask);
    }
    // Rows that a dead rotor can remove (their rank is tested); the others are facets anyway.
    bool row_touched(std::int64_t row, std::uint32_t dead_mask) const {
        return (row_rotors_[row] & dead_mask) != 0;
    }
    void check_health(const Eigen::Ref<const Vector>& k) const;

private:
    void build(const Matrix& generators, const std::vector<int>& rotor_of,
               const Matrix& centre_per_rotor, const Vector& offset_fixed, int threads,
               std::int64_t max_rows);
    bool rank_survives(std::int64_t row, std::uint32_t dead_mask) const;
    void prune();
    // evaluate(k.row(i)) for every row of k.
    Vector per_row(const Eigen::Ref<const Matrix>& k,
                   double (FacetTable::*evaluate)(const Eigen::Ref<const Vector>&) const) const;

    int rotors_ = 0;
    std::int64_t rows_ = 0;
    int dimension_ = 0;
    double subsets_ = 0.0;
    std::vector<double> data_;  // per row: W (m), a (m), b; stride 2m + 1
    // Per row: the generators in H (bit set, words_ words) and the rotors they belong to.
    int words_ = 0;
    std::vector<std::uint64_t> in_plane_;
    std::vector<std::uint32_t> row_rotors_;
    Matrix generators_;
    std::vector<int> rotor_of_;
    // Pruned affine pieces w.k + c, stride m + 1, and the box [low_, high_] of positive margins.
    std::int64_t pieces_ = 0;
    bool positive_possible_ = false;
    std::vector<double> piece_data_;
    std::array<double, kMaxRotors> low_{};
    std::array<double, kMaxRotors> high_{};
    FacetTableBuild profile_;
};

// The exact margin of a FacetTable along a path of health values, from a few rows per call.
//
// Certificate: each row's d_H(k) = min((W - a).k - b, (W + a).k + b) is concave and piecewise
// linear, so over a box B of health values its least value is exact from the box's corners
// (lb_H = the smaller of the two pieces' minima, one sum over rotors each) and its largest is at
// most ub_H (the smaller of the pieces' maxima); the same bounds give |d_H| >= lb|H| and
// |d_H| <= ub|H|. For every k in B, min_H d_H(k) <= U = min_H ub_H, so a row with lb_H > U is
// never the minimum in B (likewise for |d_H| against U| = min_H ub|H|). A refill at k0 takes the
// box B = [k0 - delta, k0 + delta] intersected with [0, 1]^m, keeps the rows that pass either
// test, and every later k inside B gets the exact toolbox value from them alone. (This implies
// the Lipschitz form: |d_H(k) - d_H(k0)| <= (||W_H||_1 + ||a_H||_1) ||k - k0||_inf.)
// Candidate sets are nested in levels whose boxes shrink by 3 (delta = 0.2, 0.067, ...), each
// computed from its parent's rows, so leaving a small box refills one small level and only
// leaving the largest box costs a pass over the whole table. A change in which rotors are dead
// (k_i = 0) forces that full pass (the rank test then runs only for touched candidates). The
// value at k is the minimum over the deepest level's rows (its box holds k), each evaluated as
// FacetTable::row_distance, so it is the full evaluation's value to the bit. Each level keeps its
// rows' coefficients as columns, so the bounds of a refill vectorise (box centre and half-widths:
// 4 products per rotor and row).
class CertifiedMargin {
public:
    explicit CertifiedMargin(std::shared_ptr<const FacetTable> table, int candidates = 16);
    double operator()(const Eigen::Ref<const Vector>& k);
    // Forget the certificate (the next call does a full pass).
    void reset() { levels_used_ = 0; }
    std::int64_t calls() const { return calls_; }
    // Refills per level (level 0: passes over the whole table).
    const std::vector<std::int64_t>& refills() const { return refills_; }
    const FacetTable& table() const { return *table_; }

private:
    static constexpr int kMaxLevels = 6;
    // Rows as columns (W_1 .. W_m, a_1 .. a_m, b, each `count` long), so that the box bounds of
    // consecutive rows vectorise.
    struct Columns {
        std::int64_t count = 0;
        std::vector<double> data;
        const double* col(int j) const { return data.data() + j * count; }
    };
    struct Level {
        std::vector<std::int64_t> rows;  // candidates (facets under the current dead rotors)
        Columns columns;                 // their W, a, b
        std::array<double, kMaxRotors> low{}, high{};  // the box
    };
    // Fills level `level` (and those below) from its parent's rows for the box around k.
    void refill(int level, const double* k);

    std::shared_ptr<const FacetTable> table_;
    int candidates_;
    int levels_used_ = 0;
    std::uint32_t dead_ = 0;
    Columns all_;  // the whole table
    std::vector<Level> levels_;
    std::vector<std::int64_t> refills_;
    // Scratch, one entry per row of the parent being refilled: its box bounds.
    std::vector<double> lb_, ub_;
    std::vector<char> keep_;
    std::int64_t calls_ = 0;
};

}  // namespace quadcap
