#pragma once
// The one place where OpenMP is used. Every parallel loop in core goes through ParallelFor,
// which also has a serial path (threads == 1). Work items must be independent; results are
// written by index, so they never depend on the number of threads.

#include <cstdint>
#include <functional>

namespace powerflex {

/// Runs body(i) for i in [begin, end). threads <= 0 means OpenMP's default; 1 is serial.
/// Dynamic scheduling with the given chunk size.
void ParallelFor(std::int64_t begin, std::int64_t end, int threads,
                 const std::function<void(std::int64_t)>& body, int chunk = 1);

/// Runs body(thread_index, i); thread_index in [0, ThreadCount(threads)) for per-thread
/// scratch buffers.
void ParallelForWithThread(std::int64_t begin, std::int64_t end, int threads,
                           const std::function<void(int, std::int64_t)>& body, int chunk = 1);

/// The number of threads ParallelFor would use.
int ThreadCount(int threads);

}  // namespace powerflex
