#include "quadcap/facet_table.hpp"

#include <cstring>
#include <unordered_map>

#include "quadcap/controllability.hpp"
#include "quadcap/recovery.hpp"

namespace quadcap {

namespace {

constexpr int kKeyLength = 2 * kMaxRotors + 1;
using Key = std::array<std::int64_t, kKeyLength>;

struct KeyHash {
    std::size_t operator()(const Key& key) const {
        std::uint64_t h = 1469598103934665603ull;
        for (std::int64_t x : key) h = (h ^ static_cast<std::uint64_t>(x)) * 1099511628211ull;
        return static_cast<std::size_t>(h);
    }
};

// Keeps the minimal masks: a subset is full rank at k iff its mask avoids the dead rotors, so a
// mask that contains another one of the same row adds nothing.
void add_mask(std::vector<std::uint32_t>& masks, std::uint32_t mask) {
    for (std::uint32_t old : masks)
        if ((old & ~mask) == 0) return;
    masks.erase(std::remove_if(masks.begin(), masks.end(),
                               [mask](std::uint32_t old) { return (mask & ~old) == 0; }),
                masks.end());
    masks.push_back(mask);
}

// Distinct rows of one enumeration task, in the order found.
struct RowCollector {
    const std::vector<int>* rotor_of = nullptr;
    int m = 0;
    double quantum = 0.0;
    std::int64_t max_rows = 0;
    std::vector<double> rows;
    std::vector<Key> keys;
    std::vector<std::vector<std::uint32_t>> masks;
    std::unordered_map<Key, std::size_t, KeyHash> index;
    std::int64_t facets = 0;
    bool overflow = false;

    void operator()(const FacetPlane& pl) {
        std::uint32_t prefix_mask = 0;
        for (int t = 0; t < pl.n - 2; ++t) prefix_mask |= 1u << (*rotor_of)[(*pl.prefix)[t]];
        const int stride = 2 * m + 1;
        std::array<double, kKeyLength> row{};
        for (int j = pl.leaf_begin; j < pl.leaf_end; ++j) {
            const double au = pl.u[j], av = pl.v[j];
            const double r = std::sqrt(au * au + av * av);
            if (!(r > kRankTolerance * pl.column_norms[j])) continue;
            ++facets;
            const double nu = -av / r, nv = au / r;  // the facet normal, in plane coordinates
            row.fill(0.0);
            for (int l = 0; l < pl.columns; ++l)
                row[(*rotor_of)[l]] += std::abs(nu * pl.u[l] + nv * pl.v[l]);
            for (int i = 0; i < m; ++i) row[m + i] = nu * pl.eu[1 + i] + nv * pl.ev[1 + i];
            row[2 * m] = nu * pl.eu[0] + nv * pl.ev[0];
            // Only |a . k + b| enters: fix the common sign of (a, b) by its first clear entry.
            for (int i = m; i <= 2 * m; ++i) {
                if (std::abs(row[i]) > quantum) {
                    if (row[i] < 0)
                        for (int t = m; t <= 2 * m; ++t) row[t] = -row[t];
                    break;
                }
            }
            Key key{};
            for (int i = 0; i < stride; ++i)
                key[i] = static_cast<std::int64_t>(std::llround(row[i] / quantum));
            const std::uint32_t mask = prefix_mask | (1u << (*rotor_of)[j]);
            auto found = index.find(key);
            if (found != index.end()) {
                add_mask(masks[found->second], mask);
                continue;
            }
            if (static_cast<std::int64_t>(keys.size()) >= max_rows) {
                overflow = true;
                continue;
            }
            index.emplace(key, keys.size());
            keys.push_back(key);
            rows.insert(rows.end(), row.begin(), row.begin() + stride);
            masks.push_back({mask});
        }
    }
};

Matrix attainable_generators(const Matrix& bf, const Vector& f_min, const Vector& f_max) {
    return bf * (0.5 * (f_max - f_min)).asDiagonal();
}

std::vector<int> identity_rotors(Eigen::Index m) {
    std::vector<int> r(m);
    for (Eigen::Index i = 0; i < m; ++i) r[i] = static_cast<int>(i);
    return r;
}

}  // namespace

FacetTable::FacetTable(const Matrix& a, const Matrix& b, const Matrix& bf, const Vector& f_min,
                       const Vector& f_max, const Vector& g, double t, int steps, int threads,
                       std::int64_t max_rows) {
    const RecoveryZonotope z = recovery_zonotope(a, b, bf, f_min, f_max, g, t, steps);
    // The margin of the origin: c(k) - 0.
    build(z.generators, z.rotor_of, z.centre_per_rotor, z.centre_fixed, threads, max_rows);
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
    const int stride = 2 * rotors_ + 1;
    data_.clear();
    offsets_.assign(1, 0);
    masks_.clear();
    rows_ = 0;
    full_rank_ = 0;

    if (n == 1) {  // one facet, the empty subset, normal +1
        if (generators.cols() == 0) {
            prune();
            return;
        }
        data_.assign(stride, 0.0);
        for (Eigen::Index j = 0; j < generators.cols(); ++j)
            data_[rotor_of[j]] += std::abs(generators(0, j));
        for (Eigen::Index i = 0; i < m; ++i) data_[m + i] = centre_per_rotor(0, i);
        data_[2 * m] = offset_fixed(0);
        masks_.push_back(0);
        offsets_.push_back(1);
        rows_ = 1;
        full_rank_ = 1;
        prune();
        return;
    }

    Matrix extras(n, m + 1);
    extras.col(0) = offset_fixed;
    extras.rightCols(m) = centre_per_rotor;
    const double scale = generators.colwise().norm().sum() +
                         centre_per_rotor.colwise().norm().sum() + offset_fixed.norm();
    RowCollector proto;
    proto.rotor_of = &rotor_of;
    proto.m = rotors_;
    proto.quantum = 1e-12 * (scale > 0.0 ? scale : 1.0);
    proto.max_rows = max_rows;
    auto parts = enumerate_facet_planes(generators, extras, proto, resolve_threads(threads));

    // Merge the tasks' rows in first-index order, so the table does not depend on threads.
    std::unordered_map<Key, std::size_t, KeyHash> index;
    std::vector<std::vector<std::uint32_t>> masks;
    bool overflow = false;
    for (auto& part : parts) {
        full_rank_ += part.facets;
        overflow = overflow || part.overflow;
        for (std::size_t r = 0; r < part.keys.size(); ++r) {
            auto found = index.find(part.keys[r]);
            if (found == index.end()) {
                if (static_cast<std::int64_t>(masks.size()) >= max_rows) {
                    overflow = true;
                    break;
                }
                index.emplace(part.keys[r], masks.size());
                data_.insert(data_.end(), part.rows.begin() + r * stride,
                             part.rows.begin() + (r + 1) * stride);
                masks.push_back(part.masks[r]);
            } else {
                for (std::uint32_t mk : part.masks[r]) add_mask(masks[found->second], mk);
            }
        }
        part = RowCollector{};  // release memory early
    }
    if (overflow)
        throw std::invalid_argument("facet table: more than " + std::to_string(max_rows) +
                                    " distinct rows; use a smaller N (or compute the margin "
                                    "directly)");
    rows_ = static_cast<std::int64_t>(masks.size());
    for (const auto& ms : masks) {
        masks_.insert(masks_.end(), ms.begin(), ms.end());
        offsets_.push_back(static_cast<std::uint32_t>(masks_.size()));
    }
    prune();
}

void FacetTable::prune() {
    const int m = rotors_;
    const int stride = m + 1;
    const std::int64_t count = 2 * rows_;
    std::vector<double> w(static_cast<std::size_t>(count * stride));
    double scale = 0.0;
    for (std::int64_t r = 0; r < rows_; ++r) {
        const double* row = &data_[r * (2 * m + 1)];
        for (int sign = 0; sign < 2; ++sign) {  // W.k - (a.k + b) and W.k + (a.k + b)
            double* piece = &w[(2 * r + sign) * stride];
            const double s = sign == 0 ? -1.0 : 1.0;
            for (int i = 0; i < m; ++i) piece[i] = row[i] + s * row[m + i];
            piece[m] = s * row[2 * m];
            for (int i = 0; i <= m; ++i) scale = std::max(scale, std::abs(piece[i]));
        }
    }
    const double tolerance = 1e-13 * (scale > 0.0 ? scale : 1.0);
    low_.fill(0.0);
    high_.fill(1.0);
    positive_possible_ = rows_ > 0;
    // 1. Bounds: for k in the positive set, piece(k) > 0, so w_i k_i > -(c + max of the rest).
    auto most = [&](const double* piece, int t) {
        return std::max(piece[t] * low_[t], piece[t] * high_[t]);
    };
    for (int sweep = 0; sweep < 50 && positive_possible_; ++sweep) {
        bool changed = false;
        for (std::int64_t p = 0; p < count && positive_possible_; ++p) {
            const double* piece = &w[p * stride];
            double total = piece[m];
            for (int t = 0; t < m; ++t) total += most(piece, t);
            if (total <= 0.0) positive_possible_ = false;
            for (int i = 0; i < m && positive_possible_; ++i) {
                const double rest = total - most(piece, i);
                if (piece[i] > 0.0) {
                    const double bound = -rest / piece[i];
                    if (bound > low_[i] + 1e-12) {
                        low_[i] = bound;
                        changed = true;
                    }
                } else if (piece[i] < 0.0) {
                    const double bound = rest / -piece[i];
                    if (bound < high_[i] - 1e-12) {
                        high_[i] = bound;
                        changed = true;
                    }
                }
                if (low_[i] > high_[i]) positive_possible_ = false;
                total = piece[m];
                for (int t = 0; t < m; ++t) total += most(piece, t);
            }
        }
        if (!changed) break;
    }
    // Relax by a hair so that rounding cannot cut off a positive margin above the zero threshold.
    for (int i = 0; i < m; ++i) {
        low_[i] = std::max(0.0, low_[i] - 1e-9);
        high_[i] = std::min(1.0, high_[i] + 1e-9);
    }
    piece_data_.clear();
    pieces_ = 0;
    if (!positive_possible_) return;

    // 2. Dominance on the box: i <= j everywhere iff max over the box of (i - j) <= 0.
    auto dominates = [&](std::int64_t i, std::int64_t j) {
        const double* a = &w[i * stride];
        const double* b = &w[j * stride];
        double worst = a[m] - b[m];
        for (int t = 0; t < m; ++t) {
            const double dw = a[t] - b[t];
            worst += std::max(dw * low_[t], dw * high_[t]);
        }
        return worst <= tolerance;
    };
    // Candidates: the minimal pieces at the box's corners (m <= 10) and at fixed pseudo-random
    // points in it.
    std::vector<char> candidate(count, 0);
    std::array<double, kMaxRotors> k{};
    auto mark_minimum = [&] {
        std::int64_t best = -1;
        double best_value = std::numeric_limits<double>::infinity();
        for (std::int64_t p = 0; p < count; ++p) {
            const double* piece = &w[p * stride];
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
            for (int t = 0; t < m; ++t) k[t] = (corner >> t & 1u) ? high_[t] : low_[t];
            mark_minimum();
        }
    }
    std::uint64_t state = 0x9E3779B97F4A7C15ull;
    for (int sample = 0; sample < 256; ++sample) {
        for (int t = 0; t < m; ++t) {
            state = state * 6364136223846793005ull + 1442695040888963407ull;
            const double u = static_cast<double>(state >> 11) * 0x1.0p-53;
            k[t] = low_[t] + u * (high_[t] - low_[t]);
        }
        mark_minimum();
    }
    std::vector<std::int64_t> candidates;
    for (std::int64_t p = 0; p < count; ++p)
        if (candidate[p]) candidates.push_back(p);
    std::vector<char> kept(count, 1);
    for (std::int64_t j = 0; j < count; ++j) {
        if (candidate[j]) continue;
        for (std::int64_t i : candidates)
            if (dominates(i, j)) {
                kept[j] = 0;
                break;
            }
    }
    // Then every survivor against every other survivor still kept (dropping j only in favour
    // of a kept piece keeps the rule exact by transitivity).
    std::vector<std::int64_t> survivors;
    for (std::int64_t p = 0; p < count; ++p)
        if (kept[p]) survivors.push_back(p);
    if (survivors.size() <= 20000) {
        for (std::int64_t j : survivors) {
            for (std::int64_t i : survivors) {
                if (i != j && kept[i] && dominates(i, j)) {
                    kept[j] = 0;
                    break;
                }
            }
        }
    }
    for (std::int64_t p = 0; p < count; ++p) {
        if (!kept[p]) continue;
        piece_data_.insert(piece_data_.end(), w.begin() + p * stride, w.begin() + (p + 1) * stride);
        ++pieces_;
    }
}

bool FacetTable::row_full_rank(std::size_t row, std::uint32_t zero_mask) const {
    for (std::uint32_t i = offsets_[row]; i < offsets_[row + 1]; ++i)
        if ((masks_[i] & zero_mask) == 0) return true;
    return false;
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
    std::uint32_t zero_mask = 0;
    for (int i = 0; i < m; ++i)
        if (k(i) == 0.0) zero_mask |= 1u << i;
    std::array<double, kMaxRotors> kk{};
    for (int i = 0; i < m; ++i) kk[i] = k(i);
    const int stride = 2 * m + 1;
    double min_d = std::numeric_limits<double>::infinity();
    double min_abs_d = min_d;
    std::int64_t facets = 0;
    const double* row = data_.data();
    for (std::int64_t r = 0; r < rows_; ++r, row += stride) {
        if (zero_mask != 0 && !row_full_rank(static_cast<std::size_t>(r), zero_mask)) continue;
        double support = 0.0, centre = row[2 * m];
        for (int i = 0; i < m; ++i) {
            support += row[i] * kk[i];
            centre += row[m + i] * kk[i];
        }
        const double d = support - std::abs(centre);
        min_d = std::min(min_d, d);
        min_abs_d = std::min(min_abs_d, std::abs(d));
        ++facets;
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
