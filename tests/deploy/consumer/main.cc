// Uses the installed powerflex: an MLP evaluated against its value by hand and, with the idl
// component, a message type and the id rule of the conversion layer. Exit 0 when every check
// holds; each failure is printed.
#include <cmath>
#include <cstdio>

#include <Eigen/Core>

#include "powerflex/core/mlp.h"
#ifdef CONSUMER_WITH_IDL
#include "powerflex/idl/conversion.h"
#include "powerflex/idl/powerflex.h"
#endif

namespace {

int failures = 0;

void Check(bool ok, const char* what) {
  std::printf("%s: %s\n", ok ? "ok" : "FAIL", what);
  if (!ok) ++failures;
}

}  // namespace

int main() {
  // 2 inputs, one tanh unit, linear output; identity normalisation. Flat parameters per layer:
  // W(0) (1 x 2), b(0), W(1) (1 x 1), b(1), so 1 * (2 + 1) + 1 * (1 + 1) = 5 of them.
  powerflex::Mlp net(2, {1});
  Check(net.num_params() == 5, "an Mlp(2, {1}) has 5 parameters");
  Eigen::VectorXd p(5);
  p << 0.5, -0.25, 0.1, 2.0, 0.3;
  net.SetParams(p);
  Eigen::VectorXd x(2);
  x << 1.0, 2.0;
  // z = 0.5 * 1 - 0.25 * 2 + 0.1 = 0.1, y = 2 tanh(0.1) + 0.3 = 0.499335...
  const double expected = 2.0 * std::tanh(0.1) + 0.3;
  const double y = net.Evaluate(x);
  std::printf("y = %.17g, by hand %.17g\n", y, expected);
  Check(std::abs(y - expected) <= 1e-15, "Mlp::Evaluate equals 2 tanh(0.1) + 0.3");
#ifdef CONSUMER_WITH_IDL
  Check(powerflex::idl::IsValidId("worker-1.a_b"), "IsValidId accepts worker-1.a_b");
  Check(!powerflex::idl::IsValidId("no spaces"), "IsValidId refuses 'no spaces'");
  powerflex::msg::WorkerStatusMsg status;
  status.threads(4);
  Check(status.threads() == 4, "a generated message type round-trips a field");
#endif
  return failures == 0 ? 0 : 1;
}
