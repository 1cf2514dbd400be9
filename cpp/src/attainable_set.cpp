#include "quadcap/attainable_set.hpp"

#include <stdexcept>
#include <string>

namespace quadcap {

void check_attainable_set(MatrixRef bf, VectorRef f_min, VectorRef f_max, VectorRef g) {
    const auto dims = [](MatrixRef x) {
        return std::to_string(x.rows()) + " x " + std::to_string(x.cols());
    };
    const auto m = bf.cols();
    if (bf.rows() < 1 || bf.rows() > kMaxDim)
        throw std::invalid_argument("B_f: expected 1 to 16 rows, got " + dims(bf));
    if (m < bf.rows())
        throw std::invalid_argument("B_f: fewer rotors (columns) than rows, got " + dims(bf));
    if (f_min.size() != m || f_max.size() != m)
        throw std::invalid_argument("f_min, f_max: expected a scalar or " + std::to_string(m) +
                                    " entries (one per column of B_f)");
    if (g.size() != bf.rows())
        throw std::invalid_argument("G: expected " + std::to_string(bf.rows()) +
                                    " entries (one per row of B_f), got " +
                                    std::to_string(g.size()));
    if (!bf.allFinite()) throw std::invalid_argument("B_f: must be finite (no NaN or inf)");
    if (!f_min.allFinite() || !f_max.allFinite())
        throw std::invalid_argument("f_min, f_max: must be finite (no NaN or inf)");
    if (!g.allFinite()) throw std::invalid_argument("G: must be finite (no NaN or inf)");
    for (Eigen::Index j = 0; j < m; ++j)
        if (f_min(j) > f_max(j))
            throw std::invalid_argument("f_min > f_max for rotor " + std::to_string(j + 1) +
                                        ": must satisfy f_min <= f_max");
}

}  // namespace quadcap
