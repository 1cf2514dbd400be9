// The most rotors quadcap handles, in one place: the facet tables' fixed-size buffers and the
// loops' max-size Eigen types are sized for it (Python: quadcap._core.MAX_ROTORS).
#pragma once

namespace quadcap {

constexpr int kMaxRotors = 16;

}  // namespace quadcap
