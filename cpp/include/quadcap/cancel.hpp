#pragma once
// Cancellation and progress of the long C++ loops (Ctrl-C and SIGTERM take effect within
// 0.5 s). One process-wide flag: Python sets it from its main thread when a signal
// arrives while a worker thread runs the C++ call (quadcap.interrupt); every long loop looks at
// it at least every few milliseconds. Loops on the calling thread throw `Cancelled` (the
// bindings turn it into KeyboardInterrupt); loops on their own std::threads return early
// (an exception must not leave a std::thread) and the caller throws after joining them.
// The same header counts progress: loops add the units they finish (trials, steps) and Python
// polls the total for its progress bar.

#include <atomic>
#include <cstdint>
#include <exception>
#include <mutex>
#include <stdexcept>
#include <system_error>
#include <thread>
#include <vector>

namespace quadcap {

struct Cancelled : std::runtime_error {
    Cancelled() : std::runtime_error("cancelled") {}
};

namespace cancel {

inline std::atomic<bool> flag{false};
inline std::atomic<std::int64_t> done{0};

inline bool requested() { return flag.load(std::memory_order_relaxed); }
inline void request() { flag.store(true, std::memory_order_relaxed); }
// Clears the flag and the progress count before a new call.
inline void reset() {
    flag.store(false);
    done.store(0);
}
inline std::int64_t progress() { return done.load(std::memory_order_relaxed); }
inline void advance(std::int64_t units) { done.fetch_add(units, std::memory_order_relaxed); }
// Adds `units` of progress; throws Cancelled when a cancellation was requested.
inline void check(std::int64_t units = 0) {
    if (units != 0) advance(units);
    if (requested()) throw Cancelled();
}

// Runs work() on the calling thread and `extra` more std::threads (as many as can be started),
// joins them all and rethrows the first exception any of them raised. work() must take its items
// from a shared counter until none are left, so that one thread alone does it all. The first
// exception is std::bad_alloc under a memory limit above all: one leaving a std::thread, or a
// joinable thread destroyed, ends the process.
template <class Work>
void run_on_threads(int extra, Work&& work) {
    std::exception_ptr error;
    std::mutex mutex;
    auto guarded = [&] {
        try {
            work();
        } catch (...) {
            const std::lock_guard<std::mutex> lock(mutex);
            if (!error) error = std::current_exception();
        }
    };
    // Every caller's work takes its items from a shared counter, so the threads that could be
    // started (none, under a memory or process limit: std::system_error EAGAIN for a thread's
    // stack) do all of it; a thread that cannot be started is not an error.
    std::vector<std::thread> pool;
    try {
        pool.reserve(static_cast<std::size_t>(extra));
        for (int t = 0; t < extra; ++t) pool.emplace_back(guarded);
    } catch (const std::system_error&) {
    } catch (const std::bad_alloc&) {
    }
    guarded();
    for (auto& t : pool) t.join();
    if (error) std::rethrow_exception(error);
}

}  // namespace cancel
}  // namespace quadcap
