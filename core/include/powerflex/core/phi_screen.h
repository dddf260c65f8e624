#pragma once
// The screen of the default Bellman-target kernel (KernelPrecision::kDoubleScreened) and of
// Decide: values of phi_{k+1} that give every group of candidates (one state's candidates) the
// same minimum of fuel + value, the same first argmin in candidate order and the same minimum
// value, bit for bit, as CostToGo::Evaluate (the double Mlp) on every candidate, while Evaluate
// itself sees only the few candidates that can be, or tie, the minimum. It applies to a
// cost-to-go whose phi_{k+1} is a network (CostToGo::NetworkAt, cost_to_go.h: an AdpModelSet's
// outside its exact tail), whatever its type.
//
// Three levels; level L keeps, per group, the candidates whose screened cost is within 2 E_L
// of the group's smallest screened cost, E_L = 2 |output scale| D_L + 1e-12 max |fuel| +
// |value| (D_L the network's OutputErrorBound for the largest input the level evaluates, with
// a factor 2 of margin; the relative term covers the rounding of the output map and of
// fuel + value):
//   1. every candidate by the float SIMD network (8 lanes; E_1 ~ 1e-1 g on trained networks:
//      the bound is a worst case over the signs of the weights);
//   2. those kept by the double SIMD network (4 lanes, FastTanh in double; E_2 ~ 1e-10 g);
//   3. those kept by Evaluate: their exact values (usually one or two per group).
// Why it is exact: a kept candidate's true cost is within E_L of its screened cost, so the
// group's true minimum is at most min + E_L, and a candidate whose screened cost exceeds
// min + 2 E_L has a true cost above it: it can neither be nor tie the minimum. Dropped
// candidates get +inf. A kept candidate whose unclamped value is surely negative (raw + E_L
// < 0) has the double value max(v, 0) = +0 exactly and is not evaluated further (the zero-cost
// plateau, where hundreds of candidates tie). A group with a non-finite screened cost (an
// overflow or NaN: no bound holds) goes to the next level whole.

#include <cstddef>

#include "powerflex/core/cost_to_go.h"

namespace powerflex {

/// How many candidates each level of the screen evaluated (accumulated over calls).
struct ScreenStats {
  long candidates = 0;     ///< level 1: float network
  long double_screen = 0;  ///< level 2: double SIMD network
  long exact = 0;          ///< level 3: double Mlp
  void Add(const ScreenStats& o) {
    candidates += o.candidates;
    double_screen += o.double_screen;
    exact += o.exact;
  }
};

namespace internal {

/// The candidates of one call: candidate c's next state is (dx[c * stride], dv[c * stride],
/// soc[c * stride]) and its stage fuel fuel[c]; group g is [group_begin[g], group_begin[g+1]),
/// group_begin[0] = 0.
struct ScreenCandidates {
  const double* dx = nullptr;
  const double* dv = nullptr;
  const double* soc = nullptr;
  long stride = 1;
  const double* fuel = nullptr;
  const std::size_t* group_begin = nullptr;
  std::size_t groups = 0;
};

/// Writes value[c] for every candidate as described above, with the network of
/// phi.NetworkAt(k1) for levels 1 and 2 and phi.Evaluate(k1, ...) for level 3. Returns false,
/// and writes nothing, if the screen does not apply: no network view for k1, or a log-scaled
/// one (its inverse map is not affine). The SIMD copies of the network are cached per thread.
bool ScreenedPhiValues(const CostToGo& phi, int k1, const ScreenCandidates& candidates,
                       double* value, ScreenStats* stats = nullptr);

}  // namespace internal
}  // namespace powerflex
