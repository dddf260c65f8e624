// J^T J of the LM trainer (core/include/powerflex/core/gram.h): every entry in the one order
// the header states, on either vector path and with any number of threads.
#include "powerflex/core/gram.h"

#include <gtest/gtest.h>

#include <cmath>
#include <cstdint>
#include <cstring>
#include <iostream>
#include <limits>
#include <random>

namespace powerflex::internal {
namespace {

std::uint64_t Bits(double x) {
  std::uint64_t b = 0;
  std::memcpy(&b, &x, sizeof b);
  return b;
}

// Columns of mixed magnitude and sign, so that a different summation order would round
// differently (checked below: the plain sequential sum differs for most entries).
Eigen::MatrixXd MakeJ(Eigen::Index n, Eigen::Index P, unsigned seed) {
  std::mt19937_64 rng(seed);
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  std::uniform_int_distribution<int> e(-20, 20);
  Eigen::MatrixXd J(n, P);
  for (Eigen::Index j = 0; j < P; ++j) {
    for (Eigen::Index s = 0; s < n; ++s) J(s, j) = std::ldexp(u(rng), e(rng));
  }
  return J;
}

TEST(GramTest, ReferenceOrderByHand) {
  // n = 7: m4 = 4, the lanes hold p0..p3 alone; c0 = (p0 + p2) + p4, c1 = (p1 + p3) + p5,
  // result = (c0 + c1) + p6. Products are exact here; the sums round (ties to even).
  const double big = std::ldexp(1.0, 53);  // 2^53: big + 1 rounds to big (ties to even)
  const double a[7] = {big, 1.0, 1.0, 1.0, 1.0, 1.0, -big};
  const double b[7] = {1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0};
  // c0 = (2^53 + 1) + 1 = 2^53 + 1 -> 2^53, then + 1 -> 2^53; c1 = 2 + 1 = 3;
  // c0 + c1 = 2^53 + 3 -> 2^53 + 4; + (-2^53) = 4.
  EXPECT_EQ(GramEntryReference(a, b, 7), 4.0);
  // The plain sequential sum: 2^53 + 1 + 1 + 1 + 1 + 1 (each + 1 lost) - 2^53 = 0.
  double seq = 0.0;
  for (int s = 0; s < 7; ++s) seq += a[s] * b[s];
  EXPECT_EQ(seq, 0.0);
  // Short columns.
  EXPECT_EQ(GramEntryReference(a + 1, b, 1), 1.0);
  EXPECT_EQ(GramEntryReference(a, b, 2), big);
  EXPECT_EQ(GramEntryReference(a + 4, b, 3), 1.0 + 1.0 - big);
}

TEST(GramTest, EveryEntryInTheReferenceOrderOnEveryPathAndAnyThreads) {
  // Which paths ran: the test is only as strong as the machine (this one has AVX-512F).
  std::cout << "best vector path: " << ToString(BestVectorIsa()) << "\n";
  int differs_from_sequential = 0;
  int entries = 0;
  for (Eigen::Index n : {1, 2, 3, 4, 5, 6, 7, 8, 9, 13, 64, 899, 900, 901, 902}) {
    for (Eigen::Index P : {1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11, 13, 113}) {
      if (n > 100 && P < 11) continue;  // keep the test short
      const Eigen::MatrixXd J = MakeJ(n, P, static_cast<unsigned>(1000 * n + P));
      Eigen::MatrixXd g1, g2, gb, g256;
      LowerGram(J, &g1, 1);  // the best path: AVX-512 where the CPU has it
      LowerGram(J, &g2, 2);
      LowerGram(J, &gb, 1, VectorIsa::kBaseline);
      LowerGram(J, &g256, 1, VectorIsa::kAvx2);
      ASSERT_EQ(g1.rows(), P);
      ASSERT_EQ(g1.cols(), P);
      for (Eigen::Index j = 0; j < P; ++j) {
        for (Eigen::Index i = 0; i < P; ++i) {
          SCOPED_TRACE(testing::Message() << "n " << n << " P " << P << " (" << i << "," << j
                                          << ")");
          if (i < j) {
            EXPECT_EQ(Bits(g1(i, j)), Bits(0.0));
            continue;
          }
          const double want = GramEntryReference(J.col(i).data(), J.col(j).data(), n);
          EXPECT_EQ(Bits(g1(i, j)), Bits(want));
          EXPECT_EQ(Bits(g2(i, j)), Bits(want));
          EXPECT_EQ(Bits(gb(i, j)), Bits(want));
          EXPECT_EQ(Bits(g256(i, j)), Bits(want));
          double seq = 0.0;
          for (Eigen::Index s = 0; s < n; ++s) seq += J(s, i) * J(s, j);
          ++entries;
          if (Bits(seq) != Bits(want)) ++differs_from_sequential;
        }
      }
    }
  }
  // The data do tell summation orders apart.
  EXPECT_GT(differs_from_sequential, entries / 4);
}

TEST(GramTest, SymmetricPartIsJTransposeJWithinRounding) {
  const Eigen::MatrixXd J = MakeJ(300, 17, 7);
  Eigen::MatrixXd g;
  LowerGram(J, &g, 2);
  const Eigen::MatrixXd full = g.selfadjointView<Eigen::Lower>();
  const Eigen::MatrixXd want = J.transpose() * J;
  const Eigen::MatrixXd absprod = J.cwiseAbs().transpose() * J.cwiseAbs();
  for (Eigen::Index j = 0; j < 17; ++j) {
    for (Eigen::Index i = 0; i < 17; ++i) {
      // |error| <= n u sum |a_s b_s| for any order of the sum.
      EXPECT_LE(std::abs(full(i, j) - want(i, j)),
                300 * std::numeric_limits<double>::epsilon() * absprod(i, j));
    }
  }
}

#if defined(EIGEN_VECTORIZE_SSE2) && !defined(EIGEN_VECTORIZE_AVX)
// The order is that of Eigen 3.4's dot product with SSE2 packets, which the trainer used
// before, so the trained models (and every documented result) stay the same bits. Only
// meaningful where Eigen itself is built for SSE2 alone (the project's default build).
TEST(GramTest, SameBitsAsEigenSse2Dot) {
  for (Eigen::Index n : {1, 2, 3, 4, 5, 6, 7, 9, 900, 901, 902, 903}) {
    const Eigen::MatrixXd J = MakeJ(n, 9, static_cast<unsigned>(n));
    Eigen::MatrixXd g;
    LowerGram(J, &g, 1);
    for (Eigen::Index j = 0; j < 9; ++j) {
      for (Eigen::Index i = j; i < 9; ++i) {
        EXPECT_EQ(Bits(g(i, j)), Bits(J.col(i).dot(J.col(j)))) << "n " << n << " (" << i << ","
                                                               << j << ")";
      }
    }
  }
}
#endif

}  // namespace
}  // namespace powerflex::internal
