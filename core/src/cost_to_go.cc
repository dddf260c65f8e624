#include "powerflex/core/cost_to_go.h"

#include "powerflex/core/check.h"

namespace powerflex {

void EvaluateNetworkView(const NetworkView& view, const Eigen::Ref<const Eigen::Matrix3Xd>& X,
                         Eigen::Ref<Eigen::VectorXd> out) {
  PF_CHECK(view.net != nullptr);
  const Mlp& net = *view.net;
  thread_local MlpWorkspace ws;
  if (!view.soc_only) {
    net.Evaluate(X, out, &ws);
  } else {
    // Fixed demand: the network sees [SoC] only.
    thread_local Eigen::MatrixXd soc;
    if (soc.cols() < X.cols()) soc.resize(1, X.cols());
    soc.leftCols(X.cols()) = X.row(2);
    net.Evaluate(soc.leftCols(X.cols()), out, &ws);
  }
  const double s = view.log_scale_g;
  if (s > 0.0) out = s * out.array().min(50.0).exp() - s;  // inverse of log1p(V/s)
  if (view.clamp_nonnegative) out = out.cwiseMax(0.0);
}

}  // namespace powerflex
