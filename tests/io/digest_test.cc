// SHA-256 (FIPS 180-2 vectors), the streaming hasher's byte layout, and the config and cycle
// digests.

#include "powerflex/io/digest.h"

#include <gtest/gtest.h>

#include <cstdint>
#include <functional>
#include <string>
#include <vector>

#include "powerflex/io/config_loader.h"

namespace powerflex::io {
namespace {

constexpr char kAbc[] = "ba7816bf8f01cfea414140de5dae2223b00361a396177a9cb410ff61f20015ad";
constexpr char kEmpty[] = "e3b0c44298fc1c149afbf4c8996fb92427ae41e4649b934ca495991b7852b855";
// FIPS 180-2 appendix B.2: "abcdbcdecdefdefgefghfghighijhijkijkljklmklmnlmnomnopnopq".
constexpr char kTwoBlock[] = "248d6a61d20638b8e5c026930c3e6039a33ce45964ff2167f6ecedd419db06c1";

TEST(DigestTest, FipsVectors) {
  EXPECT_EQ(Sha256Hex("abc"), kAbc);
  EXPECT_EQ(Sha256Hex(""), kEmpty);
  EXPECT_EQ(Sha256Hex("abcdbcdecdefdefgefghfghighijhijkijkljklmklmnlmnomnopnopq"), kTwoBlock);
  const char bytes[] = {'a', 'b', 'c'};
  EXPECT_EQ(Sha256Hex(bytes, sizeof(bytes)), kAbc);
}

TEST(DigestTest, StreamingEqualsOneShotAndDigestDoesNotEndTheStream) {
  Sha256 h;
  EXPECT_EQ(h.HexDigest(), kEmpty);
  h.Update("ab");
  EXPECT_EQ(h.HexDigest(), Sha256Hex("ab"));
  h.Update("c");
  EXPECT_EQ(h.HexDigest(), kAbc);
  EXPECT_EQ(h.HexDigest(), kAbc);  // repeatable
}

TEST(DigestTest, MovedHasherKeepsItsState) {
  Sha256 a;
  a.Update("a");
  Sha256 b = std::move(a);
  b.Update("bc");
  EXPECT_EQ(b.HexDigest(), kAbc);
}

TEST(DigestTest, DoubleIsLittleEndianIeee) {
  // 1.0 = 0x3FF0000000000000; -2.5 = 0xC004000000000000.
  const unsigned char one[] = {0, 0, 0, 0, 0, 0, 0xf0, 0x3f};
  const unsigned char minus_2_5[] = {0, 0, 0, 0, 0, 0, 0x04, 0xc0};
  Sha256 h;
  h.Update(1.0);
  EXPECT_EQ(h.HexDigest(), Sha256Hex(one, sizeof(one)));
  h.Update(-2.5);
  std::vector<unsigned char> both(one, one + 8);
  both.insert(both.end(), minus_2_5, minus_2_5 + 8);
  EXPECT_EQ(h.HexDigest(), Sha256Hex(both.data(), both.size()));
}

TEST(DigestTest, Int64IsLittleEndianTwosComplement) {
  const unsigned char minus_2[] = {0xfe, 0xff, 0xff, 0xff, 0xff, 0xff, 0xff, 0xff};
  const unsigned char value[] = {0x08, 0x07, 0x06, 0x05, 0x04, 0x03, 0x02, 0x01};
  Sha256 a;
  a.Update(std::int64_t{-2});
  EXPECT_EQ(a.HexDigest(), Sha256Hex(minus_2, sizeof(minus_2)));
  Sha256 b;
  b.Update(std::int64_t{0x0102030405060708});
  EXPECT_EQ(b.HexDigest(), Sha256Hex(value, sizeof(value)));
}

TEST(DigestTest, ConfigDigestIsTheCanonicalJsonHash) {
  const ProblemConfig c;
  const std::string dump = ConfigToJson(c).dump();
  // Canonical: sorted keys ("adp" first, "hidden_layers" first inside it), no whitespace.
  EXPECT_EQ(dump.rfind("{\"adp\":{\"clamp_nonnegative\":true,\"ensemble_size\":1,\"exact_tail_steps\":0,\"fit_kernel\":true,"
                       "\"focus_fraction\":0.5,"
                       "\"focus_half_width_dv_mps\":0.5,\"focus_half_width_dx_m\":1.0,"
                       "\"focus_half_width_soc\":0.02,\"focus_passes\":0,"
                       "\"fortify_with_fixed_demand\":false,\"hidden_layers\":[8,8],"
                       "\"holdout_fraction\":0.1,",
                       0),
            0u)
      << dump;
  EXPECT_EQ(dump.find(' '), std::string::npos);
  EXPECT_EQ(ConfigDigest(c), Sha256Hex(dump));
  EXPECT_EQ(ConfigDigest(c).size(), 64u);
  EXPECT_EQ(ConfigDigest(ProblemConfig{}), ConfigDigest(c));
}

TEST(DigestTest, ConfigDigestChangesWithAnyValue) {
  const std::string base = ConfigDigest(ProblemConfig{});
  const std::vector<std::function<void(ProblemConfig*)>> changes = {
      [](ProblemConfig* c) { c->vehicle.mass_kg = 1351.0; },
      [](ProblemConfig* c) { c->vehicle.mass_kg = 1350.0000000000002; },  // one ulp
      [](ProblemConfig* c) { c->time_step_s = 0.5; },
      [](ProblemConfig* c) { c->initial_state[2] = 0.61; },
      [](ProblemConfig* c) { c->bounds.terminal_soc.hi = 0.66; },
      [](ProblemConfig* c) { c->bounds.forbid_reverse = false; },
      [](ProblemConfig* c) { c->input_grid.dT_step_Nm = 5.0; },
      [](ProblemConfig* c) { c->engine.torque_scale = 1.1; },
      [](ProblemConfig* c) { c->reach.cell_dv_mps = 0.1; },
      [](ProblemConfig* c) { c->dp.soc_step = 0.001; },
      [](ProblemConfig* c) {
        c->adp.hidden_layers = {8, 8, 8};
      },
      [](ProblemConfig* c) { c->adp.seed = 2; },
      [](ProblemConfig* c) { c->adp.refine_w_e = true; },
      [](ProblemConfig* c) { c->fuel_comp.kappa_g_per_unit_soc = 0.0; },
      [](ProblemConfig* c) { c->fuel_comp.in_objective = true; },
      [](ProblemConfig* c) { c->adp.fortify_with_fixed_demand = true; },
      [](ProblemConfig* c) { c->adp.focus_passes = 1; },
      [](ProblemConfig* c) { c->adp.focus_fraction = 0.25; },
      [](ProblemConfig* c) { c->adp.focus_half_width_soc = 0.01; },
      [](ProblemConfig* c) { c->adp.ensemble_size = 2; },
      [](ProblemConfig* c) { c->adp.exact_tail_steps = 12; },
      [](ProblemConfig* c) { c->adp.fit_kernel = false; },
  };
  std::vector<std::string> seen{base};
  for (std::size_t i = 0; i < changes.size(); ++i) {
    ProblemConfig c;
    changes[i](&c);
    const std::string d = ConfigDigest(c);
    for (const std::string& other : seen) EXPECT_NE(d, other) << "change " << i;
    seen.push_back(d);
  }
}

TEST(DigestTest, CycleDigest) {
  DriveCycle c;
  c.name = "a";
  c.time_step_s = 1.0;
  c.speed_mps = {0.0, -2.5};
  // dt = 1.0, then the speeds 0.0 and -2.5, each 8 little-endian IEEE bytes.
  const unsigned char bytes[] = {0, 0, 0, 0, 0, 0, 0xf0, 0x3f, 0, 0, 0,    0,
                                 0, 0, 0, 0, 0, 0, 0,    0,    0, 0, 0x04, 0xc0};
  EXPECT_EQ(CycleDigest(c), Sha256Hex(bytes, sizeof(bytes)));

  DriveCycle renamed = c;
  renamed.name = "b";
  EXPECT_EQ(CycleDigest(renamed), CycleDigest(c));
  DriveCycle faster = c;
  faster.speed_mps[1] = 2.5;
  EXPECT_NE(CycleDigest(faster), CycleDigest(c));
  DriveCycle finer = c;
  finer.time_step_s = 0.1;
  EXPECT_NE(CycleDigest(finer), CycleDigest(c));
}

}  // namespace
}  // namespace powerflex::io
