// 12 x 12 column-major kernels built twice on x86-64, for the baseline the wheel targets and
// for AVX2 with FMA (x86-64-v3: Intel since 2013, AMD since 2015), the one for the CPU chosen
// when the module loads. Eigen picks its vector instructions when it is compiled, so it
// cannot be built twice in one module; a kernel here is written once over Columns<W>, columns
// of 12 doubles as 12 / W vectors of W lanes (GCC/Clang vector extensions), and instantiated
// with W = 2 (SSE2) and W = 4 (AVX2). Internal to the core's sources (the smoother and the
// filter's prior).
#pragma once

#include <cmath>
#include <cstdlib>
#include <string_view>

namespace quadcap::columns {

constexpr int kN = 12;  // the augmented state; column j of a matrix a is a + j * kN

template <int W>
struct Columns {
    typedef double Lane __attribute__((vector_size(8 * W)));
    typedef double Unaligned __attribute__((vector_size(8 * W), aligned(8), may_alias));
    static constexpr int kParts = kN / W;
    struct Column {
        Lane part[kParts];
    };
    static Column zero() { return Column{}; }
    static Column load(const double* a) {
        Column c;
        for (int q = 0; q < kParts; ++q) c.part[q] = *reinterpret_cast<const Unaligned*>(a + W * q);
        return c;
    }
    static void store(const Column& c, double* a) {
        for (int q = 0; q < kParts; ++q) *reinterpret_cast<Unaligned*>(a + W * q) = c.part[q];
    }
    static void add(Column& y, double s, const Column& x) {  // y += s x
        for (int q = 0; q < kParts; ++q) y.part[q] += s * x.part[q];
    }
    static void scale(Column& y, double s) {
        for (int q = 0; q < kParts; ++q) y.part[q] *= s;
    }
    static double at(const Column& c, int i) { return c.part[i / W][i % W]; }
};

// Whether the AVX2 builds run: the CPU has x86-64-v3, and the environment variable
// QUADCAP_CPU is not "baseline" (which runs the baseline builds anywhere, as the tests do to
// check them on an AVX2 machine). False off x86-64, and without GCC 12 or later (the first
// to know x86-64-v3 as a target and a CPU test).
inline bool avx2() {
#if defined(__x86_64__) && defined(__GNUC__) && !defined(__clang__) && __GNUC__ >= 12
    const char* choice = std::getenv("QUADCAP_CPU");
    if (choice != nullptr && std::string_view(choice) == "baseline") return false;
    __builtin_cpu_init();
    return __builtin_cpu_supports("x86-64-v3");
#else
    return false;
#endif
}

}  // namespace quadcap::columns

// Marks the AVX2 build of a kernel: `QUADCAP_AVX2 void f_avx2(...) { f<4>(...); }` beside a
// plain `void f_baseline(...) { f<2>(...); }`, and columns::avx2() chooses between them.
#if defined(__x86_64__) && defined(__GNUC__) && !defined(__clang__) && __GNUC__ >= 12
#define QUADCAP_AVX2 __attribute__((target("arch=x86-64-v3")))
#else
#define QUADCAP_AVX2
#endif
