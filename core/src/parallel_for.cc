#include "powerflex/core/parallel_for.h"

#include <omp.h>

namespace powerflex {

int ThreadCount(int threads) { return threads > 0 ? threads : omp_get_max_threads(); }

void ParallelFor(std::int64_t begin, std::int64_t end, int threads,
                 const std::function<void(std::int64_t)>& body, int chunk) {
  ParallelForWithThread(
      begin, end, threads, [&body](int, std::int64_t i) { body(i); }, chunk);
}

void ParallelForWithThread(std::int64_t begin, std::int64_t end, int threads,
                           const std::function<void(int, std::int64_t)>& body, int chunk) {
  const int n = ThreadCount(threads);
  if (n <= 1 || end - begin <= 1) {
    for (std::int64_t i = begin; i < end; ++i) body(0, i);
    return;
  }
#pragma omp parallel for num_threads(n) schedule(dynamic, chunk)
  for (std::int64_t i = begin; i < end; ++i) body(omp_get_thread_num(), i);
}

}  // namespace powerflex
