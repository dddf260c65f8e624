// Eigen float GEMM compiled with -mavx2 -mfma: the machine's dense matrix-multiply rate for
// the instruction set of the kernel's fast path.
#include <Eigen/Core>

namespace powerflex::bench {

double GemmAvx2(int n, int reps) {
  Eigen::MatrixXf A = Eigen::MatrixXf::Random(n, n);
  Eigen::MatrixXf B = Eigen::MatrixXf::Random(n, n);
  Eigen::MatrixXf C = Eigen::MatrixXf::Zero(n, n);
  for (int r = 0; r < reps; ++r) C.noalias() += A * B;
  return static_cast<double>(C(0, 0));
}

}  // namespace powerflex::bench
