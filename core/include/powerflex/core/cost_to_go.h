#pragma once
// The cost-to-go phi_k of Eq. (36) and Algorithm 2, as the decisions see it: exact DP tables
// (dp.h), the trained networks (adp.h) and ECMS (ecms.h) implement it.
//
// Decide (controller.h) and the Bellman-target kernel (bellman_kernel.h) can go faster when
// phi_k is one network with a known output map: they then evaluate most candidates by
// single- and double-precision SIMD copies of it (the screen of phi_screen.h, the kernel's
// kFloat path) and call Evaluate only on the few that can still be the minimum. Such a
// cost-to-go says so by overriding NetworkAt; nothing in those paths knows its type.

#include <Eigen/Core>

#include "powerflex/core/mlp.h"

namespace powerflex {

/// The network behind phi_k (CostToGo::NetworkAt): a view into the cost-to-go, valid while
/// it lives and is not modified. What it promises, and the fast paths rely on for their
/// bit-for-bit equality with Evaluate: phi_k(X) is EvaluateNetworkView(view, X), i.e.
///   y = net(X.row(2))     when soc_only (fixed demand: the network sees [SoC]),
///   y = net(X)            otherwise ([dx, dv, SoC]), with net = Mlp::Evaluate;
///   y = s exp(min(y, 50)) - s   when log_scale_g = s > 0 (the inverse of log1p(V / s));
///   y = max(y, 0)         when clamp_nonnegative.
struct NetworkView {
  const Mlp* net = nullptr;        ///< null: phi_k is not such a network (the default)
  bool soc_only = false;           ///< inputs [SoC] rather than [dx, dv, SoC]
  bool clamp_nonnegative = false;  ///< output clamped at 0 (AdpOptions::clamp_nonnegative)
  double log_scale_g = 0.0;        ///< > 0: the network fits log(1 + V / s), g (AdpOptions)
  explicit operator bool() const { return net != nullptr; }
};

/// out(i) = phi(X.col(i)) by the formula of NetworkView, X rows = [dx, dv, SoC]; view.net not
/// null. Thread-safe (one workspace per thread).
void EvaluateNetworkView(const NetworkView& view, const Eigen::Ref<const Eigen::Matrix3Xd>& X,
                         Eigen::Ref<Eigen::VectorXd> out);

/// A cost-to-go approximation phi_k for k = 1 .. N (k = N is evaluated as the exact psi by
/// the callers, never through this interface).
class CostToGo {
 public:
  virtual ~CostToGo() = default;
  /// out(i) = phi_k(X.col(i)), X rows = [dx, dv, SoC]. Must be thread-safe.
  virtual void Evaluate(int k, const Eigen::Ref<const Eigen::Matrix3Xd>& X,
                        Eigen::Ref<Eigen::VectorXd> out) const = 0;
  /// The network behind phi_k, if phi_k is one (see NetworkView); by default none, and every
  /// candidate goes through Evaluate. An override that returns a view for k must make
  /// Evaluate(k, ...) exactly EvaluateNetworkView(NetworkAt(k), ...), bit for bit (the easy
  /// way: implement Evaluate by it). Must be thread-safe and cheap (called once per decision).
  virtual NetworkView NetworkAt(int k) const {
    static_cast<void>(k);
    return {};
  }
};

}  // namespace powerflex
