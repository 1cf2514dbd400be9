#include "quadcap/facet_table.hpp"

#include <algorithm>
#include <chrono>
#include <cstring>

#include "quadcap/attainable_set.hpp"
#include "quadcap/cancel.hpp"
#include "quadcap/recovery.hpp"

namespace quadcap {

namespace {

double seconds_since(std::chrono::steady_clock::time_point start) {
    return std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
}

// The rows of one enumeration task, in the order found: W, a, b per hyperplane and the bit set of
// the generators lying in it.
struct RowCollector {
    const std::vector<int>* rotor_of = nullptr;
    int m = 0;
    int words = 0;
    std::int64_t max_rows = 0;
    std::vector<double> rows;
    std::vector<std::uint64_t> in_plane;
    std::vector<std::uint32_t> rotors;
    std::int64_t planes = 0;
    std::int64_t nodes = 0;  // prefixes extended (for_each_facet_plane)
    bool overflow = false;

    void operator()(const FacetPlane& pl) {
        const int stride = 2 * m + 1;
        ++planes;
        for (int c = 0; c < pl.leaf_count; ++c) {
            if (static_cast<std::int64_t>(rotors.size()) >= max_rows) {
                overflow = true;
                return;
            }
            const int j = pl.leaves[c];
            const double au = pl.u[j], av = pl.v[j];
            const double r = std::sqrt(au * au + av * av);
            const double nu = -av / r, nv = au / r;  // the facet normal, in plane coordinates
            const std::size_t at = rows.size();
            rows.resize(at + stride, 0.0);
            double* row = &rows[at];
            const std::size_t bits = in_plane.size();
            in_plane.resize(bits + words, 0);
            std::uint32_t mask = 0;
            for (int l = 0; l < pl.columns; ++l) {
                const double x = std::abs(nu * pl.u[l] + nv * pl.v[l]);
                row[(*rotor_of)[l]] += x;
                if (x <= kRankTolerance * pl.column_norms[l]) {
                    in_plane[bits + l / 64] |= std::uint64_t{1} << (l % 64);
                    mask |= 1u << (*rotor_of)[l];
                }
            }
            for (int i = 0; i < m; ++i) row[m + i] = nu * pl.eu[1 + i] + nv * pl.ev[1 + i];
            row[2 * m] = nu * pl.eu[0] + nv * pl.ev[0];
            rotors.push_back(mask);
        }
    }
};

std::vector<int> identity_rotors(Eigen::Index m) {
    std::vector<int> r(m);
    for (Eigen::Index i = 0; i < m; ++i) r[i] = static_cast<int>(i);
    return r;
}

}  // namespace

FacetTable::FacetTable(const Matrix& a, const Matrix& b, const Matrix& bf, const Vector& f_min,
                       const Vector& f_max, const Vector& g, double t, int steps, int threads,
                       std::int64_t max_rows) {
    const auto start = std::chrono::steady_clock::now();
    const RecoveryZonotope z = recovery_zonotope(a, b, bf, f_min, f_max, g, t, steps);
    const double zonotope = seconds_since(start);
    // The margin of the origin: c(k) - 0.
    build(z.generators, z.rotor_of, z.centre_per_rotor, z.centre_fixed, threads, max_rows);
    profile_.zonotope = zonotope;
}

FacetTable::FacetTable(const Matrix& bf, const Vector& f_min, const Vector& f_max,
                       const Vector& g) {
    check_attainable_set(bf, f_min, f_max, g);
    // c(k) - G = B_f diag(k) f_mid - G.
    build(attainable_generators(bf, f_min, f_max), identity_rotors(bf.cols()),
          bf * (0.5 * (f_max + f_min)).asDiagonal(), -g, 1, kDefaultMaxRows);
}

FacetTable::FacetTable(const Matrix& generators, const std::vector<int>& rotor_of,
                       const Matrix& centre_per_rotor, const Vector& offset_fixed, int threads,
                       std::int64_t max_rows) {
    build(generators, rotor_of, centre_per_rotor, offset_fixed, threads, max_rows);
}

void FacetTable::build(const Matrix& generators, const std::vector<int>& rotor_of,
                       const Matrix& centre_per_rotor, const Vector& offset_fixed, int threads,
                       std::int64_t max_rows) {
    const auto n = generators.rows();
    const auto m = centre_per_rotor.cols();
    if (n < 1 || n > kMaxDim) throw std::invalid_argument("facet table: dimension must be 1..16");
    if (m < 1 || m > kMaxRotors)
        throw std::invalid_argument("facet table: expected 1 to 16 rotors, got " +
                                    std::to_string(m));
    if (static_cast<Eigen::Index>(rotor_of.size()) != generators.cols() ||
        centre_per_rotor.rows() != n || offset_fixed.size() != n)
        throw std::invalid_argument("facet table: inconsistent zonotope shapes");
    for (int r : rotor_of)
        if (r < 0 || r >= m) throw std::invalid_argument("facet table: rotor index out of range");
    rotors_ = static_cast<int>(m);
    dimension_ = static_cast<int>(n);
    subsets_ = binomial(static_cast<int>(generators.cols()), static_cast<int>(n) - 1);
    generators_ = generators;
    rotor_of_ = rotor_of;
    words_ = static_cast<int>((generators.cols() + 63) / 64);
    const int stride = 2 * rotors_ + 1;
    data_.clear();
    in_plane_.clear();
    row_rotors_.clear();
    rows_ = 0;
    profile_ = FacetTableBuild{};
    const auto start = std::chrono::steady_clock::now();

    if (n == 1) {  // one facet, the empty subset, normal +1
        if (generators.cols() > 0) {
            data_.assign(stride, 0.0);
            for (Eigen::Index j = 0; j < generators.cols(); ++j)
                data_[rotor_of[j]] += std::abs(generators(0, j));
            for (Eigen::Index i = 0; i < m; ++i) data_[m + i] = centre_per_rotor(0, i);
            data_[2 * m] = offset_fixed(0);
            in_plane_.assign(words_, 0);
            row_rotors_.push_back(0);
            rows_ = 1;
        }
    } else {
        Matrix extras(n, m + 1);
        extras.col(0) = offset_fixed;
        extras.rightCols(m) = centre_per_rotor;
        RowCollector proto;
        proto.rotor_of = &rotor_of;
        proto.m = rotors_;
        proto.words = words_;
        proto.max_rows = max_rows;
        auto parts = enumerate_facet_planes(generators, extras, proto, resolve_threads(threads));
        // Each hyperplane is found once (through its greedy basis); concatenating the tasks in
        // first-index order keeps the table independent of the thread count.
        bool overflow = false;
        for (auto& part : parts) {
            overflow = overflow || part.overflow;
            profile_.planes += part.planes;
            profile_.nodes += part.nodes;
            rows_ += static_cast<std::int64_t>(part.rotors.size());
            overflow = overflow || rows_ > max_rows;
            if (overflow) break;
            data_.insert(data_.end(), part.rows.begin(), part.rows.end());
            in_plane_.insert(in_plane_.end(), part.in_plane.begin(), part.in_plane.end());
            row_rotors_.insert(row_rotors_.end(), part.rotors.begin(), part.rotors.end());
            part = RowCollector{};  // release memory early
        }
        if (overflow)
            throw std::invalid_argument("facet table: more than " + std::to_string(max_rows) +
                                        " rows; use a smaller N (or compute the margin "
                                        "directly)");
    }
    profile_.enumeration = seconds_since(start);
    prune();
}

bool FacetTable::rank_survives(std::int64_t row, std::uint32_t dead_mask) const {
    // Gram-Schmidt over the live generators in H, with the enumeration's rank tolerance.
    const int n = dimension_;
    if (n == 1) return (row_rotors_[row] & dead_mask) == 0 || generators_.cols() > 0;
    std::array<std::array<double, kMaxDim>, kMaxDim> basis{};
    int rank = 0;
    const std::uint64_t* bits = &in_plane_[row * words_];
    for (Eigen::Index l = 0; l < generators_.cols() && rank < n - 1; ++l) {
        if (!(bits[l / 64] >> (l % 64) & 1u) || (dead_mask >> rotor_of_[l] & 1u)) continue;
        std::array<double, kMaxDim> x{};
        double norm2 = 0.0;
        for (int i = 0; i < n; ++i) {
            x[i] = generators_(i, l);
            norm2 += x[i] * x[i];
        }
        for (int pass = 0; pass < 2; ++pass)  // twice is enough (Kahan)
            for (int b = 0; b < rank; ++b) {
                double dot = 0.0;
                for (int i = 0; i < n; ++i) dot += basis[b][i] * x[i];
                for (int i = 0; i < n; ++i) x[i] -= dot * basis[b][i];
            }
        double left = 0.0;
        for (int i = 0; i < n; ++i) left += x[i] * x[i];
        left = std::sqrt(left);
        if (!(left > kRankTolerance * std::sqrt(norm2))) continue;
        for (int i = 0; i < n; ++i) basis[rank][i] = x[i] / left;
        ++rank;
    }
    return rank == n - 1;
}

namespace {

// The 2 x rows affine pieces w.k + c of m(k) = min over rows of d_H(k) (facet_table.hpp), stride
// m + 1: W.k - (a.k + b) and W.k + (a.k + b) of each row, and the largest coefficient's size.
struct Pieces {
    std::vector<double> w;
    int m = 0;
    std::int64_t count = 0;
    double scale = 0.0;
    const double* operator[](std::int64_t p) const { return &w[p * (m + 1)]; }
};

using HealthBound = std::array<double, kMaxRotors>;

Pieces affine_pieces(const std::vector<double>& data, std::int64_t rows, int m) {
    Pieces out;
    out.m = m;
    out.count = 2 * rows;
    const int stride = m + 1;
    out.w.resize(static_cast<std::size_t>(out.count * stride));
    for (std::int64_t r = 0; r < rows; ++r) {
        const double* row = &data[r * (2 * m + 1)];
        for (int sign = 0; sign < 2; ++sign) {  // W.k - (a.k + b) and W.k + (a.k + b)
            double* piece = &out.w[(2 * r + sign) * stride];
            const double s = sign == 0 ? -1.0 : 1.0;
            for (int i = 0; i < m; ++i) piece[i] = row[i] + s * row[m + i];
            piece[m] = s * row[2 * m];
            for (int i = 0; i <= m; ++i) out.scale = std::max(out.scale, std::abs(piece[i]));
        }
    }
    return out;
}

// Pruning step 1, bounds: for k in the positive set every piece is > 0, so w_i k_i > -(c + the
// largest value of the rest over the box); propagated to a fixed point (at most 50 sweeps).
// False when no k in the box can have every piece > 0.
bool propagate_bounds(const Pieces& pieces, HealthBound& low, HealthBound& high, int& sweeps) {
    const int m = pieces.m;
    bool possible = true;
    auto most = [&](const double* piece, int t) {
        return std::max(piece[t] * low[t], piece[t] * high[t]);
    };
    for (int sweep = 0; sweep < 50 && possible; ++sweep) {
        ++sweeps;
        bool changed = false;
        for (std::int64_t p = 0; p < pieces.count && possible; ++p) {
            const double* piece = pieces[p];
            double total = piece[m];
            for (int t = 0; t < m; ++t) total += most(piece, t);
            if (total <= 0.0) possible = false;
            for (int i = 0; i < m && possible; ++i) {
                const double rest = total - most(piece, i);
                if (piece[i] > 0.0) {
                    const double bound = -rest / piece[i];
                    if (bound > low[i] + 1e-12) {
                        low[i] = bound;
                        changed = true;
                    }
                } else if (piece[i] < 0.0) {
                    const double bound = rest / -piece[i];
                    if (bound < high[i] - 1e-12) {
                        high[i] = bound;
                        changed = true;
                    }
                }
                if (low[i] > high[i]) possible = false;
                total = piece[m];
                for (int t = 0; t < m; ++t) total += most(piece, t);
            }
        }
        if (!changed) break;
    }
    return possible;
}

// Relaxes the bounds by a hair so that rounding cannot cut off a positive margin above the zero
// threshold.
void relax_bounds(HealthBound& low, HealthBound& high, int m) {
    for (int i = 0; i < m; ++i) {
        low[i] = std::max(0.0, low[i] - 1e-9);
        high[i] = std::min(1.0, high[i] + 1e-9);
    }
}

// Piece i <= piece j everywhere in the box iff the largest value of i - j there is <= 0.
bool dominates(const Pieces& pieces, const HealthBound& low, const HealthBound& high,
               double tolerance, std::int64_t i, std::int64_t j) {
    const int m = pieces.m;
    const double* a = pieces[i];
    const double* b = pieces[j];
    double worst = a[m] - b[m];
    for (int t = 0; t < m; ++t) {
        const double dw = a[t] - b[t];
        worst += std::max(dw * low[t], dw * high[t]);
    }
    return worst <= tolerance;
}

// The dominance step's candidates: the pieces that are the minimum at one of the box's corners
// (m <= 10) or at one of 256 fixed pseudo-random points in it.
std::vector<std::int64_t> minimal_pieces(const Pieces& pieces, const HealthBound& low,
                                         const HealthBound& high) {
    const int m = pieces.m;
    const std::int64_t count = pieces.count;
    std::vector<char> candidate(count, 0);
    std::array<double, kMaxRotors> k{};
    auto mark_minimum = [&] {
        std::int64_t best = -1;
        double best_value = std::numeric_limits<double>::infinity();
        for (std::int64_t p = 0; p < count; ++p) {
            const double* piece = pieces[p];
            double v = piece[m];
            for (int t = 0; t < m; ++t) v += piece[t] * k[t];
            if (v < best_value) {
                best_value = v;
                best = p;
            }
        }
        if (best >= 0) candidate[best] = 1;
    };
    if (m <= 10) {
        for (std::uint32_t corner = 0; corner < (1u << m); ++corner) {
            for (int t = 0; t < m; ++t) k[t] = (corner >> t & 1u) ? high[t] : low[t];
            mark_minimum();
        }
    }
    std::uint64_t state = 0x9E3779B97F4A7C15ull;
    for (int sample = 0; sample < 256; ++sample) {
        for (int t = 0; t < m; ++t) {
            state = state * 6364136223846793005ull + 1442695040888963407ull;
            const double u = static_cast<double>(state >> 11) * 0x1.0p-53;
            k[t] = low[t] + u * (high[t] - low[t]);
        }
        mark_minimum();
    }
    std::vector<std::int64_t> out;
    for (std::int64_t p = 0; p < count; ++p)
        if (candidate[p]) out.push_back(p);
    return out;
}

// Pruning step 2, dominance: which pieces to keep (1) after dropping each piece that a candidate
// dominates, then (up to 20000 survivors) each survivor that another survivor still kept
// dominates (dropping j only in favour of a kept piece keeps the rule exact by transitivity).
std::vector<char> undominated(const Pieces& pieces, const HealthBound& low,
                              const HealthBound& high, double tolerance,
                              FacetTableBuild& profile) {
    const auto start = std::chrono::steady_clock::now();
    const std::int64_t count = pieces.count;
    const std::vector<std::int64_t> candidates = minimal_pieces(pieces, low, high);
    std::vector<char> is_candidate(count, 0);
    for (std::int64_t p : candidates) is_candidate[p] = 1;
    std::vector<char> kept(count, 1);
    for (std::int64_t j = 0; j < count; ++j) {
        if ((j & 255) == 0) cancel::check();
        if (is_candidate[j]) continue;
        for (std::int64_t i : candidates)
            if (dominates(pieces, low, high, tolerance, i, j)) {
                kept[j] = 0;
                break;
            }
    }
    std::vector<std::int64_t> survivors;
    for (std::int64_t p = 0; p < count; ++p)
        if (kept[p]) survivors.push_back(p);
    profile.candidates = seconds_since(start);
    profile.survivors = static_cast<std::int64_t>(survivors.size());
    const auto pairwise = std::chrono::steady_clock::now();
    if (survivors.size() <= 20000) {
        for (std::int64_t j : survivors) {
            if ((j & 63) == 0) cancel::check();
            for (std::int64_t i : survivors) {
                if (i != j && kept[i] && dominates(pieces, low, high, tolerance, i, j)) {
                    kept[j] = 0;
                    break;
                }
            }
        }
    }
    profile.pairwise = seconds_since(pairwise);
    return kept;
}

// Dominance costs (corners + samples) x pieces; past this many pieces all are kept (the clipped
// margin stays exact, only slower).
constexpr std::int64_t kDominanceMaxPieces = 200000;

}  // namespace

void FacetTable::prune() {
    const int m = rotors_;
    const auto start = std::chrono::steady_clock::now();
    Pieces pieces = affine_pieces(data_, rows_, m);
    const double tolerance = 1e-13 * (pieces.scale > 0.0 ? pieces.scale : 1.0);
    low_.fill(0.0);
    high_.fill(1.0);
    positive_possible_ = rows_ > 0 && propagate_bounds(pieces, low_, high_, profile_.sweeps);
    relax_bounds(low_, high_, m);
    profile_.bounds = seconds_since(start);
    piece_data_.clear();
    pieces_ = 0;
    if (!positive_possible_) return;
    if (pieces.count > kDominanceMaxPieces) {
        pieces_ = pieces.count;
        piece_data_ = std::move(pieces.w);
        return;
    }
    const std::vector<char> kept = undominated(pieces, low_, high_, tolerance, profile_);
    const int stride = m + 1;
    for (std::int64_t p = 0; p < pieces.count; ++p) {
        if (!kept[p]) continue;
        piece_data_.insert(piece_data_.end(), pieces.w.begin() + p * stride,
                           pieces.w.begin() + (p + 1) * stride);
        ++pieces_;
    }
}

void FacetTable::check_health(const Eigen::Ref<const Vector>& k) const {
    if (k.size() != rotors_)
        throw std::invalid_argument("k: expected " + std::to_string(rotors_) +
                                    " rotor health values, got " + std::to_string(k.size()));
    for (int i = 0; i < rotors_; ++i)
        if (!(k(i) >= 0.0 && k(i) <= 1.0))
            throw std::invalid_argument("k: rotor health must be in [0, 1], got k[" +
                                        std::to_string(i) + "] = " + std::to_string(k(i)));
}

double FacetTable::clipped_margin(const Eigen::Ref<const Vector>& k) const {
    check_health(k);
    if (!positive_possible_) return 0.0;
    const int m = rotors_;
    std::array<double, kMaxRotors> kk{};
    for (int i = 0; i < m; ++i) {
        kk[i] = k(i);
        if (kk[i] < low_[i] || kk[i] > high_[i]) return 0.0;
    }
    double value = std::numeric_limits<double>::infinity();
    const double* piece = piece_data_.data();
    for (std::int64_t p = 0; p < pieces_; ++p, piece += m + 1) {
        double v = piece[m];
        for (int i = 0; i < m; ++i) v += piece[i] * kk[i];
        value = std::min(value, v);
    }
    return value >= kZeroMargin ? value : 0.0;
}

double FacetTable::margin(const Eigen::Ref<const Vector>& k) const {
    check_health(k);
    const int m = rotors_;
    std::uint32_t dead = 0;
    std::array<double, kMaxRotors> kk{};
    for (int i = 0; i < m; ++i) {
        kk[i] = k(i);
        if (kk[i] == 0.0) dead |= 1u << i;
    }
    double min_d = std::numeric_limits<double>::infinity();
    double min_abs_d = min_d;
    std::int64_t facets = 0;
    // Rows a dead rotor touches may have stopped being facets: test them lazily, in increasing
    // order of d and |d|, only as far as they could lower either minimum.
    std::vector<std::pair<double, std::int64_t>> touched;
    for (std::int64_t r = 0; r < rows_; ++r) {
        const double d = row_distance(r, kk.data());
        if (dead != 0 && row_touched(r, dead)) {
            touched.emplace_back(d, r);
            continue;
        }
        min_d = std::min(min_d, d);
        min_abs_d = std::min(min_abs_d, std::abs(d));
        ++facets;
    }
    if (!touched.empty()) {
        std::sort(touched.begin(), touched.end());
        for (const auto& [d, r] : touched) {
            if (!(d < min_d)) break;
            if (rank_survives(r, dead)) {
                min_d = d;
                ++facets;
                break;
            }
        }
        for (auto& t : touched) t.first = std::abs(t.first);
        std::sort(touched.begin(), touched.end());
        for (const auto& [a, r] : touched) {
            if (!(a < min_abs_d)) break;
            if (rank_survives(r, dead)) {
                min_abs_d = a;
                ++facets;
                break;
            }
        }
    }
    return toolbox_margin(min_d, min_abs_d, facets);
}

Vector FacetTable::per_row(const Eigen::Ref<const Matrix>& k,
                           double (FacetTable::*evaluate)(const Eigen::Ref<const Vector>&)
                               const) const {
    if (k.cols() != rotors_)
        throw std::invalid_argument("k: expected " + std::to_string(rotors_) +
                                    " columns (one per rotor), got " + std::to_string(k.cols()));
    Vector out(k.rows());
    Vector row(rotors_);
    for (Eigen::Index i = 0; i < k.rows(); ++i) {
        if ((i & 15) == 0) cancel::check();
        row = k.row(i).transpose();
        out(i) = (this->*evaluate)(row);
    }
    return out;
}

Vector FacetTable::margins(const Eigen::Ref<const Matrix>& k) const {
    return per_row(k, &FacetTable::margin);
}

Vector FacetTable::clipped_margins(const Eigen::Ref<const Matrix>& k) const {
    return per_row(k, &FacetTable::clipped_margin);
}

Matrix FacetTable::weights() const {
    Matrix w(rows_, rotors_);
    const int stride = 2 * rotors_ + 1;
    for (std::int64_t r = 0; r < rows_; ++r)
        for (int i = 0; i < rotors_; ++i) w(r, i) = data_[r * stride + i];
    return w;
}

Matrix FacetTable::centre_weights() const {
    Matrix w(rows_, rotors_);
    const int stride = 2 * rotors_ + 1;
    for (std::int64_t r = 0; r < rows_; ++r)
        for (int i = 0; i < rotors_; ++i) w(r, i) = data_[r * stride + rotors_ + i];
    return w;
}

Vector FacetTable::centre_offsets() const {
    Vector b(rows_);
    const int stride = 2 * rotors_ + 1;
    for (std::int64_t r = 0; r < rows_; ++r) b(r) = data_[r * stride + 2 * rotors_];
    return b;
}

}  // namespace quadcap

namespace quadcap {

namespace {

// The largest box's half-width (rotor health units) and the shrink factor between levels.
constexpr double kFirstBox = 0.2;
constexpr double kBoxRatio = 3.0;

// Bounds of rows [0, count) (columns w, a, b) over the box with centre c and half-widths h: for
// a piece p.k + q, min over the box = p.c + q - |p|.h and max = p.c + q + |p|.h, with
// p = W -/+ a, q = -/+ b. Cloned for AVX2 where the CPU has it (no FMA: the same roundings).
__attribute__((target_clones("avx2", "default"))) void box_bounds(
    const double* const* w, const double* const* a, const double* b, int m, std::int64_t count,
    const double* c, const double* h, double* lb, double* ub, double* min_ub,
    double* min_abs_ub) {
    constexpr int kBlock = 64;
    double wc[kBlock], ac[kBlock], s1[kBlock], s2[kBlock];
    // Per-lane minima of ub and max(|lb|, |ub|), reduced at the end (vectorises, unlike a
    // running std::min over doubles).
    double lane_ub[kBlock], lane_abs[kBlock];
    for (int t = 0; t < kBlock; ++t) lane_ub[t] = lane_abs[t] = std::numeric_limits<double>::infinity();
    for (std::int64_t r0 = 0; r0 < count; r0 += kBlock) {
        const int len = static_cast<int>(std::min<std::int64_t>(kBlock, count - r0));
        for (int t = 0; t < len; ++t) {
            wc[t] = 0.0;
            ac[t] = b[r0 + t];
            s1[t] = 0.0;
            s2[t] = 0.0;
        }
        for (int i = 0; i < m; ++i) {
            const double* wi = w[i] + r0;
            const double* ai = a[i] + r0;
            const double ci = c[i], hi = h[i];
            for (int t = 0; t < len; ++t) {
                wc[t] += wi[t] * ci;
                ac[t] += ai[t] * ci;
                s1[t] += std::abs(wi[t] - ai[t]) * hi;
                s2[t] += std::abs(wi[t] + ai[t]) * hi;
            }
        }
        for (int t = 0; t < len; ++t) {
            const double l = wc[t] - std::max(ac[t] + s1[t], s2[t] - ac[t]);
            const double u = wc[t] + std::min(s1[t] - ac[t], s2[t] + ac[t]);
            lb[r0 + t] = l;
            ub[r0 + t] = u;
            lane_ub[t] = std::min(lane_ub[t], u);
            lane_abs[t] = std::min(lane_abs[t], std::max(std::abs(l), std::abs(u)));
        }
    }
    *min_ub = *min_abs_ub = std::numeric_limits<double>::infinity();
    for (int t = 0; t < kBlock; ++t) {
        *min_ub = std::min(*min_ub, lane_ub[t]);
        *min_abs_ub = std::min(*min_abs_ub, lane_abs[t]);
    }
}

// keep[t] = 1 when row t's bounds pass either test: lb <= cut_d, or the least |d| over the box
// (0 when the box straddles d = 0) <= cut_abs.
__attribute__((target_clones("avx2", "default"))) void candidates_by_bounds(
    const double* lb, const double* ub, std::int64_t count, double cut_d, double cut_abs,
    char* keep) {
    for (std::int64_t t = 0; t < count; ++t) {
        const double l = lb[t], u = ub[t];
        const double least_abs = (l <= 0.0 && u >= 0.0) ? 0.0 : std::min(std::abs(l), std::abs(u));
        keep[t] = static_cast<char>((l <= cut_d) | (least_abs <= cut_abs));
    }
}

}  // namespace

CertifiedMargin::CertifiedMargin(std::shared_ptr<const FacetTable> table, int candidates)
    : table_(std::move(table)), candidates_(candidates) {
    if (!table_) throw std::invalid_argument("certified margin: null facet table");
    if (candidates < 1) throw std::invalid_argument("certified margin: candidates must be >= 1");
    levels_.resize(kMaxLevels);
    refills_.assign(kMaxLevels, 0);
    const int m = table_->rotors();
    const std::int64_t rows = table_->size();
    if (rows > candidates_) {
        all_.count = rows;
        all_.data.resize(static_cast<std::size_t>((2 * m + 1) * rows));
        for (std::int64_t r = 0; r < rows; ++r) {
            const double* row = table_->row(r);
            for (int j = 0; j <= 2 * m; ++j) all_.data[j * rows + r] = row[j];
        }
        lb_.resize(rows);
        ub_.resize(rows);
        keep_.resize(rows);
    }
}

double CertifiedMargin::operator()(const Eigen::Ref<const Vector>& k) {
    table_->check_health(k);
    ++calls_;
    const int m = table_->rotors();
    if (table_->size() <= candidates_) return table_->margin(k);  // a few rows: all, every time
    std::array<double, kMaxRotors> kk{};
    std::uint32_t dead = 0;
    for (int i = 0; i < m; ++i) {
        kk[i] = k(i);
        if (kk[i] == 0.0) dead |= 1u << i;
    }
    // The shallowest level whose box does not hold k is refilled (with those below it).
    int stale = levels_used_;  // none
    if (levels_used_ == 0 || dead != dead_) {
        stale = -1;  // the whole table
    } else {
        for (int level = 0; level < levels_used_ && stale == levels_used_; ++level) {
            const Level& box = levels_[level];
            for (int i = 0; i < m; ++i)
                if (kk[i] < box.low[i] || kk[i] > box.high[i]) {
                    stale = level;
                    break;
                }
        }
    }
    dead_ = dead;
    if (stale < levels_used_) refill(std::max(stale, 0), kk.data());
    // The deepest level holds every facet that can set either minimum in its box, which holds k.
    double min_d = std::numeric_limits<double>::infinity(), min_abs_d = min_d;
    const std::vector<std::int64_t>& rows = levels_[levels_used_ - 1].rows;
    for (std::int64_t r : rows) {
        const double d = table_->row_distance(r, kk.data());
        min_d = std::min(min_d, d);
        min_abs_d = std::min(min_abs_d, std::abs(d));
    }
    return toolbox_margin(min_d, min_abs_d, static_cast<std::int64_t>(rows.size()));
}

void CertifiedMargin::refill(int level, const double* k) {
    ++refills_[level];
    const int m = table_->rotors();
    const bool whole = level == 0;
    const Columns& src = whole ? all_ : levels_[level - 1].columns;
    const std::vector<std::int64_t>* parent = whole ? nullptr : &levels_[level - 1].rows;
    const std::int64_t count = src.count;
    constexpr double kInf = std::numeric_limits<double>::infinity();
    Level& out = levels_[level];
    double delta = kFirstBox;
    for (int i = 0; i < level; ++i) delta /= kBoxRatio;
    std::array<double, kMaxRotors> centre{}, half{};
    for (int i = 0; i < m; ++i) {
        out.low[i] = std::max(0.0, k[i] - delta);
        out.high[i] = std::min(1.0, k[i] + delta);
        centre[i] = 0.5 * (out.low[i] + out.high[i]);
        half[i] = 0.5 * (out.high[i] - out.low[i]);
    }

    // Pass 1: box bounds per row, and U = the least upper bounds over the parent's facets. Only
    // the whole table holds rows that dead rotors may have removed: they are rank-tested lazily,
    // in increasing order of their upper bounds, only as far as they could lower U.
    std::array<const double*, kMaxRotors> w{}, a{};
    for (int i = 0; i < m; ++i) {
        w[i] = src.col(i);
        a[i] = src.col(m + i);
    }
    double u_d = kInf, u_abs = kInf;
    box_bounds(w.data(), a.data(), src.col(2 * m), m, count, centre.data(), half.data(),
               lb_.data(), ub_.data(), &u_d, &u_abs);
    auto abs_upper = [&](std::int64_t t) { return std::max(std::abs(lb_[t]), std::abs(ub_[t])); };
    std::vector<std::int64_t> touched;  // only with dead rotors
    if (whole && dead_ != 0) {
        u_d = u_abs = kInf;
        for (std::int64_t t = 0; t < count; ++t) {
            if (table_->row_touched(t, dead_)) {
                touched.push_back(t);
                continue;
            }
            u_d = std::min(u_d, ub_[t]);
            u_abs = std::min(u_abs, abs_upper(t));
        }
    }
    std::vector<signed char> status;  // touched rows: 0 untested, 1 facet, -1 no facet
    auto is_facet = [&](std::size_t i) {
        if (status[i] == 0) status[i] = table_->row_is_facet(touched[i], dead_) ? 1 : -1;
        return status[i] > 0;
    };
    if (!touched.empty()) {
        status.assign(touched.size(), 0);
        std::vector<std::size_t> order(touched.size());
        for (std::size_t i = 0; i < order.size(); ++i) order[i] = i;
        std::sort(order.begin(), order.end(),
                  [&](std::size_t x, std::size_t y) { return ub_[touched[x]] < ub_[touched[y]]; });
        for (std::size_t i : order) {
            if (!(ub_[touched[i]] < u_d)) break;
            if (is_facet(i)) {
                u_d = ub_[touched[i]];
                break;
            }
        }
        std::sort(order.begin(), order.end(), [&](std::size_t x, std::size_t y) {
            return abs_upper(touched[x]) < abs_upper(touched[y]);
        });
        for (std::size_t i : order) {
            if (!(abs_upper(touched[i]) < u_abs)) break;
            if (is_facet(i)) {
                u_abs = abs_upper(touched[i]);
                break;
            }
        }
    }

    // Pass 2: the candidates (a hair of slack against rounding in the bounds), copied as columns.
    const double cut_d = u_d + 1e-12 * (1.0 + std::abs(u_d));
    const double cut_abs = u_abs + 1e-12 * (1.0 + std::abs(u_abs));
    candidates_by_bounds(lb_.data(), ub_.data(), count, cut_d, cut_abs, keep_.data());
    out.rows.clear();
    for (std::int64_t t = 0; t < count; ++t)
        if (keep_[t]) out.rows.push_back(t);  // a position in the parent for now
    if (!touched.empty()) {  // drop the touched candidates that are no facets
        std::size_t next = 0, kept = 0;
        for (std::int64_t t : out.rows) {
            while (next < touched.size() && touched[next] < t) ++next;
            if (next < touched.size() && touched[next] == t && !is_facet(next)) continue;
            out.rows[kept++] = t;
        }
        out.rows.resize(kept);
    }
    const auto kept = static_cast<std::int64_t>(out.rows.size());
    out.columns.count = kept;
    out.columns.data.resize(static_cast<std::size_t>((2 * m + 1) * kept));
    for (int j = 0; j <= 2 * m; ++j) {
        const double* from = src.col(j);
        double* to = out.columns.data.data() + j * kept;
        for (std::int64_t t = 0; t < kept; ++t) to[t] = from[out.rows[t]];
    }
    if (!whole)
        for (auto& r : out.rows) r = (*parent)[r];
    levels_used_ = level + 1;
    if (kept > candidates_ && level + 1 < kMaxLevels) refill(level + 1, k);
}

}  // namespace quadcap
