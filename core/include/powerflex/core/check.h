#pragma once
// Developer invariants: always on (also in release builds), abort with file:line.

#include <cstdio>
#include <cstdlib>

#define PF_CHECK(cond)                                                                  \
  do {                                                                                  \
    if (!(cond)) {                                                                      \
      std::fprintf(stderr, "%s:%d: invariant violated: %s\n", __FILE__, __LINE__, #cond); \
      std::abort();                                                                     \
    }                                                                                   \
  } while (false)
