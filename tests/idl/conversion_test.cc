// Round trips core -> message -> core: every value must come back exactly (bit for bit for
// doubles), compared with the original objects, never with numbers printed by the code.

#include "powerflex/idl/conversion.h"

#include <gtest/gtest.h>

#include <cmath>
#include <cstring>
#include <limits>

#include "powerflex/io/config_loader.h"
#include "powerflex/io/digest.h"
#include "test_util.h"

namespace powerflex::idl {
namespace {

bool BitEqual(double a, double b) { return std::memcmp(&a, &b, sizeof a) == 0; }

bool BitEqual(const Eigen::VectorXd& a, const Eigen::VectorXd& b) {
  return a.size() == b.size() &&
         std::memcmp(a.data(), b.data(), sizeof(double) * static_cast<std::size_t>(a.size())) == 0;
}

// A flexible-mode set with two trained-looking networks: NW-initialised weights (all
// different, none zero), a non-trivial normalisation and a fit summary with a NaN holdout.
AdpModelSet MakeSet() {
  AdpModelSet set(Mode::kFlexible, 5, /*clamp_nonnegative=*/false, /*log_scale_g=*/2.5);
  for (int k : {1, 3}) {
    Mlp net(3, {8, 5});
    net.InitializeNguyenWidrow(static_cast<std::uint64_t>(100 + k));
    MlpNormalization norm;
    norm.input_offset = Eigen::Vector3d(0.1, -0.2, 0.6);
    norm.input_scale = Eigen::Vector3d(3.5, 2.5, 0.1 + k);
    norm.output_offset = 12.345678901234567;
    norm.output_scale = 1.0 / 3.0;
    net.set_normalization(norm);
    FitSummary fit;
    fit.iterations = 17 + k;
    fit.termination =
        k == 1 ? FitSummary::Termination::kParamChange : FitSummary::Termination::kMuLimit;
    fit.train_rmse = 0.1 / 7.0;
    fit.holdout_rmse = std::numeric_limits<double>::quiet_NaN();
    fit.effective_params = 42.25;
    fit.alpha = 1e-3 / 3.0;
    fit.beta = 7.0 / 3.0;
    set.Set(k, net, fit);
  }
  return set;
}

TEST(ModelConversion, RoundTripIsBitExact) {
  const AdpModelSet set = MakeSet();
  const msg::ModelMsg m = ToModelMsg("job-1", set, 3, 7, std::string(64, 'a'));
  EXPECT_EQ(m.step(), 3);
  EXPECT_EQ(m.version(), 7u);
  EXPECT_EQ(m.steps_total(), 5);
  EXPECT_EQ(m.layer_sizes(), (std::vector<std::int32_t>{3, 8, 5, 1}));
  // 8*(3+1) + 5*(8+1) + 1*(5+1) parameters.
  EXPECT_EQ(m.params().size(), 32u + 45u + 6u);

  const JobContext job{"job-1", 5, Mode::kFlexible, std::string(64, 'a')};
  ASSERT_TRUE(ValidateModelMsg(m, job, 0).ok) << ValidateModelMsg(m, job, 0).reason;

  const ModelStep back = FromModelMsg(m);
  const Mlp& orig = set.net(3);
  EXPECT_EQ(back.step, 3);
  EXPECT_EQ(back.version, 7u);
  EXPECT_EQ(back.net.layer_sizes(), orig.layer_sizes());
  EXPECT_TRUE(BitEqual(back.net.params(), orig.params()));
  EXPECT_TRUE(BitEqual(back.net.normalization().input_offset, orig.normalization().input_offset));
  EXPECT_TRUE(BitEqual(back.net.normalization().input_scale, orig.normalization().input_scale));
  EXPECT_TRUE(BitEqual(back.net.normalization().output_offset, orig.normalization().output_offset));
  EXPECT_TRUE(BitEqual(back.net.normalization().output_scale, orig.normalization().output_scale));
  const FitSummary& f = set.fit(3);
  EXPECT_EQ(back.fit.iterations, f.iterations);
  EXPECT_EQ(back.fit.termination, f.termination);
  EXPECT_TRUE(BitEqual(back.fit.train_rmse, f.train_rmse));
  EXPECT_TRUE(std::isnan(back.fit.holdout_rmse));
  EXPECT_TRUE(BitEqual(back.fit.effective_params, f.effective_params));
  EXPECT_TRUE(BitEqual(back.fit.alpha, f.alpha));
  EXPECT_TRUE(BitEqual(back.fit.beta, f.beta));

  // The same function: evaluating both networks gives identical outputs.
  Eigen::Matrix3Xd X(3, 4);
  X << 0.0, 1.0, -2.0, 3.0, 0.5, -1.0, 2.0, 0.0, 0.55, 0.6, 0.65, 0.52;
  Eigen::VectorXd y_orig(4), y_back(4);
  MlpWorkspace ws;
  orig.Evaluate(X, y_orig, &ws);
  back.net.Evaluate(X, y_back, &ws);
  EXPECT_TRUE(BitEqual(y_orig, y_back));
}

// Every way a fit can end crosses DDS: a model whose fit stopped by the (opt-in) RMSE stall
// rule, say, must not be refused by the workers and controllers.
TEST(ModelConversion, EveryTerminationIsAccepted) {
  using T = FitSummary::Termination;
  const JobContext job{"job-1", 5, Mode::kFlexible, std::string(64, 'a')};
  for (T t : {T::kParamChange, T::kMaxIterations, T::kMuLimit, T::kGradient, T::kRmseStall}) {
    AdpModelSet set = MakeSet();
    FitSummary fit = set.fit(3);
    fit.termination = t;
    set.Set(3, set.net(3), fit);
    const msg::ModelMsg m = ToModelMsg("job-1", set, 3, 7, std::string(64, 'a'));
    EXPECT_EQ(m.fit_termination(), ToString(t));
    ASSERT_TRUE(ValidateModelMsg(m, job, 0).ok) << ToString(t) << ": "
                                                 << ValidateModelMsg(m, job, 0).reason;
    EXPECT_EQ(FromModelMsg(m).fit.termination, t);
  }
}

TEST(ModelConversion, ApplyBuildsAnEquivalentSet) {
  const AdpModelSet set = MakeSet();
  const msg::ModelMsg m1 = ToModelMsg("job-1", set, 1, 1, "");
  const msg::ModelMsg m3 = ToModelMsg("job-1", set, 3, 1, "");
  AdpModelSet rebuilt = MakeModelSet(m1);
  EXPECT_EQ(rebuilt.mode(), Mode::kFlexible);
  EXPECT_EQ(rebuilt.steps(), 5);
  EXPECT_FALSE(rebuilt.clamp_nonnegative());
  EXPECT_EQ(rebuilt.log_scale_g(), 2.5);
  ApplyModelMsg(m1, &rebuilt);
  ApplyModelMsg(m3, &rebuilt);
  for (int k = 0; k < 5; ++k) {
    ASSERT_EQ(rebuilt.Has(k), set.Has(k)) << k;
    if (set.Has(k)) {
      EXPECT_TRUE(BitEqual(rebuilt.net(k).params(), set.net(k).params())) << k;
    }
  }
  // A model of another shape of job does not go in.
  AdpModelSet fixed(Mode::kFixed, 5);
  EXPECT_THROW(ApplyModelMsg(m1, &fixed), std::invalid_argument);
  AdpModelSet clamped(Mode::kFlexible, 5, /*clamp_nonnegative=*/true, 2.5);
  EXPECT_THROW(ApplyModelMsg(m1, &clamped), std::invalid_argument);
}

TEST(ModelConversion, FixedModeNetworkHasOneInput) {
  AdpModelSet set(Mode::kFixed, 2);
  Mlp net(1, {4});
  net.InitializeNguyenWidrow(9);
  set.Set(0, net, FitSummary{});
  const msg::ModelMsg m = ToModelMsg("j", set, 0, 1, "");
  EXPECT_EQ(m.mode(), 0);
  EXPECT_EQ(m.input_offset().size(), 1u);
  const JobContext job{"j", 2, Mode::kFixed, ""};
  EXPECT_TRUE(ValidateModelMsg(m, job, 0).ok) << ValidateModelMsg(m, job, 0).reason;
  EXPECT_TRUE(BitEqual(FromModelMsg(m).net.params(), net.params()));
}

TEST(ModelConversion, ToModelMsgRejectsMissingStep) {
  const AdpModelSet set = MakeSet();
  EXPECT_THROW(ToModelMsg("job-1", set, 0, 1, ""), std::invalid_argument);
  EXPECT_THROW(ToModelMsg("job-1", set, 1, 0, ""), std::invalid_argument);
  EXPECT_THROW(ToModelMsg("bad id", set, 1, 1, ""), std::invalid_argument);
}

TEST(ReachConversion, RoundTripIsExact) {
  ReachGrid grid;
  grid.dx_lo_m = -3.5;
  grid.dv_lo_mps = -2.5;
  grid.cell_dx_m = 0.05;
  grid.cell_dv_mps = 0.1;
  grid.nx = 3;
  grid.nv = 2;
  std::vector<ReachLayer> layers(3);
  for (std::size_t k = 0; k < layers.size(); ++k) {
    for (int c = 0; c < grid.cells(); ++c) {
      layers[k].soc_lo.push_back(0.5f + 0.01f * static_cast<float>(c) +
                                 1e-7f * static_cast<float>(k));
      layers[k].soc_hi.push_back(0.7f - 0.003f * static_cast<float>(c));
    }
  }
  layers[1].soc_lo[4] = 1.0f;  // an empty cell: lo > hi
  layers[1].soc_hi[4] = 0.0f;
  const ReachableSets reach = ReachableSets::FromLayers(Mode::kFlexible, grid, layers);

  const JobContext job{"job-1", 2, Mode::kFlexible, ""};
  std::vector<ReachLayer> back_layers;
  for (int k = 0; k <= 2; ++k) {
    const msg::ReachLayerMsg m = ToReachLayerMsg("job-1", reach, k);
    ASSERT_TRUE(ValidateReachLayerMsg(m, job, Limits{}, &grid).ok)
        << ValidateReachLayerMsg(m, job, Limits{}, &grid).reason;
    const ReachLayerStep s = FromReachLayerMsg(m);
    EXPECT_EQ(s.step, k);
    EXPECT_EQ(s.grid.nx, 3);
    EXPECT_EQ(s.grid.nv, 2);
    EXPECT_EQ(s.grid.dx_lo_m, grid.dx_lo_m);
    EXPECT_EQ(s.grid.dv_lo_mps, grid.dv_lo_mps);
    EXPECT_EQ(s.grid.cell_dx_m, grid.cell_dx_m);
    EXPECT_EQ(s.grid.cell_dv_mps, grid.cell_dv_mps);
    EXPECT_EQ(s.layer.soc_lo, layers[static_cast<std::size_t>(k)].soc_lo);
    EXPECT_EQ(s.layer.soc_hi, layers[static_cast<std::size_t>(k)].soc_hi);
    back_layers.push_back(s.layer);
  }
  const ReachableSets rebuilt = ReachableSets::FromLayers(Mode::kFlexible, grid, back_layers);
  EXPECT_TRUE(rebuilt.layer(1).CellEmpty(4));
  EXPECT_FALSE(rebuilt.layer(1).CellEmpty(3));
  EXPECT_THROW(ToReachLayerMsg("job-1", reach, 3), std::invalid_argument);
}

TEST(TaskConversion, RoundTripIsExact) {
  Eigen::Matrix3Xd states(3, 4);
  states << 0.1, -0.2, 1.0 / 3.0, 3.5, -2.5, 0.0, 1e-300, 2.0, 0.55, 0.6, 0.65, 0.7;
  const msg::TaskMsg m = ToTaskMsg("job-1", 7, 123456789012345ULL, 2, "worker-3", 400, states);
  EXPECT_EQ(m.count(), 4);
  ASSERT_EQ(m.states().size(), 12u);
  // Column-major, one state after the other.
  EXPECT_EQ(m.states()[3], -0.2);
  EXPECT_EQ(m.states()[4], 0.0);
  EXPECT_EQ(m.states()[5], 0.6);
  const JobContext job{"job-1", 10, Mode::kFlexible, ""};
  EXPECT_TRUE(ValidateTaskMsg(m, job, "worker-3").ok) << ValidateTaskMsg(m, job, "worker-3").reason;
  const Eigen::Matrix3Xd back = FromTaskMsg(m);
  EXPECT_TRUE(test::CompareMatrices(back, states, 0.0));
  EXPECT_EQ(m.task_id(), 123456789012345ULL);
  EXPECT_EQ(m.attempt(), 2u);
  EXPECT_EQ(m.first_sample(), 400);
}

TEST(ResultConversion, RoundTripIsExact) {
  Eigen::Matrix3Xd states = Eigen::Matrix3Xd::Zero(3, 3);
  const msg::TaskMsg task = ToTaskMsg("job-1", 4, 99, 1, "worker-1", 30, states);
  Eigen::VectorXd targets(3);
  targets << 1.0 / 7.0, std::numeric_limits<double>::quiet_NaN(), 250.5;
  const std::vector<Input> argmin{{150.0, -10.0}, {0.0, 0.0}, {0.0, 20.0}};
  const std::vector<TargetStatus> status{TargetStatus::kOk, TargetStatus::kNoAdmissibleInput,
                                         TargetStatus::kOk};
  const msg::ResultMsg m = ToResultMsg(task, "worker-2", targets, argmin, status, 0.25);
  EXPECT_EQ(m.task_id(), 99u);
  EXPECT_EQ(m.first_sample(), 30);
  EXPECT_EQ(m.attempt(), 1u);
  EXPECT_EQ(m.status(), kResultOk);
  const JobContext job{"job-1", 10, Mode::kFlexible, ""};
  ASSERT_TRUE(ValidateResultMsg(m, job, task).ok) << ValidateResultMsg(m, job, task).reason;
  const TaskResult r = FromResultMsg(m);
  EXPECT_EQ(r.task_id, 99u);
  EXPECT_EQ(r.first_sample, 30);
  EXPECT_TRUE(test::CompareMatrices(r.targets, targets, 0.0));  // NaN == NaN there
  ASSERT_EQ(r.argmin.size(), 3u);
  for (std::size_t i = 0; i < 3; ++i) {
    EXPECT_EQ(r.argmin[i].w_e_rad_s, argmin[i].w_e_rad_s);
    EXPECT_EQ(r.argmin[i].dT_Nm, argmin[i].dT_Nm);
    EXPECT_EQ(r.sample_status[i], status[i]);
  }
  EXPECT_EQ(r.compute_s, 0.25);
  EXPECT_THROW(ToResultMsg(task, "worker-2", targets.head(2), argmin, status, 0.0),
               std::invalid_argument);
}

TEST(ResultConversion, ErrorResultIsValidAndNotDecoded) {
  const msg::TaskMsg task =
      ToTaskMsg("job-1", 4, 5, 0, "worker-1", 0, Eigen::Matrix3Xd::Zero(3, 2));
  const msg::ResultMsg m =
      ToErrorResultMsg(task, "worker-1", kResultMissingInputs, "no phi_5", 0.0);
  const JobContext job{"job-1", 10, Mode::kFlexible, ""};
  EXPECT_TRUE(ValidateResultMsg(m, job, task).ok) << ValidateResultMsg(m, job, task).reason;
  EXPECT_EQ(m.error_message(), "no phi_5");
  EXPECT_THROW(FromResultMsg(m), std::invalid_argument);
  EXPECT_THROW(ToErrorResultMsg(task, "worker-1", kResultOk, "", 0.0), std::invalid_argument);
}

ProblemConfig SomeConfig() {
  ProblemConfig c;
  c.vehicle.mass_kg = 1400.125;
  c.adp.hidden_layers = {6, 4};
  c.adp.seed = 12345678901234567890ULL;
  c.fuel_comp.kappa_g_per_unit_soc = 123.456;
  return c;
}

TEST(JobConversion, RoundTripRebuildsTheSameJob) {
  const ProblemConfig config = SomeConfig();
  const DriveCycle cycle = test::MakeCycle({0.0, 1.5, 3.0, 2.25, 0.0}, 1.0, "tiny");
  const EngineMapData& engine = test::PriusEngine();
  const msg::JobSpec m = ToJobSpec("job-7", 3, config, cycle, engine, Mode::kFlexible);
  EXPECT_EQ(m.steps(), 4);
  EXPECT_EQ(m.config_digest(), io::ConfigDigest(config));
  EXPECT_EQ(m.cycle_digest(), io::CycleDigest(cycle));

  JobContent job;
  const ValidationResult r = ValidateJobSpec(m, "job-7", 3, Limits{}, &job);
  ASSERT_TRUE(r.ok) << r.reason;
  EXPECT_EQ(job.job_id, "job-7");
  EXPECT_EQ(job.epoch, 3u);
  EXPECT_EQ(job.mode, Mode::kFlexible);
  EXPECT_EQ(job.steps, 4);
  // The decoded config is the same config: same digest, same TOML, spot-checked fields.
  EXPECT_EQ(io::ConfigDigest(job.config), io::ConfigDigest(config));
  EXPECT_EQ(io::ConfigToToml(job.config), io::ConfigToToml(config));
  EXPECT_EQ(job.config.vehicle.mass_kg, 1400.125);
  EXPECT_EQ(job.config.adp.seed, 12345678901234567890ULL);
  EXPECT_EQ(job.config.adp.hidden_layers, (std::vector<int>{6, 4}));
  ASSERT_TRUE(job.config.fuel_comp.kappa_g_per_unit_soc.has_value());
  EXPECT_EQ(*job.config.fuel_comp.kappa_g_per_unit_soc, 123.456);
  EXPECT_EQ(job.cycle.name, "tiny");
  EXPECT_EQ(job.cycle.time_step_s, 1.0);
  EXPECT_EQ(job.cycle.speed_mps, cycle.speed_mps);
  EXPECT_EQ(job.engine.speed_rad_s, engine.speed_rad_s);
  EXPECT_EQ(job.engine.torque_Nm, engine.torque_Nm);
  EXPECT_EQ(job.engine.fuel_g_s, engine.fuel_g_s);
  EXPECT_EQ(job.engine.full_load_speed_rad_s, engine.full_load_speed_rad_s);
  EXPECT_EQ(job.engine.full_load_torque_Nm, engine.full_load_torque_Nm);
  const JobContext ctx = job.Context();
  EXPECT_EQ(ctx.job_id, "job-7");
  EXPECT_EQ(ctx.steps, 4);
  EXPECT_EQ(ctx.config_digest, io::ConfigDigest(config));

  // FromJobSpec gives the same.
  const JobContent again = FromJobSpec(m);
  EXPECT_EQ(again.config_digest, job.config_digest);
  EXPECT_EQ(again.cycle_digest, job.cycle_digest);
}

TEST(Topics, NamesArePrefixed) {
  EXPECT_EQ(TopicName("pf/test-1", kModelTopic.name), "pf/test-1/model");
  EXPECT_EQ(TopicName("pf/", kTaskTopic.name), "pf/task");
  EXPECT_EQ(TopicName("", kJobTopic.name), "job");
  EXPECT_EQ(TaskFilterParameter("worker-1"), "'worker-1'");
  EXPECT_TRUE(IsValidId("a.B_c-9"));
  EXPECT_FALSE(IsValidId(""));
  EXPECT_FALSE(IsValidId("it's"));
  EXPECT_FALSE(IsValidId(std::string(65, 'x')));
  EXPECT_TRUE(IsValidId(std::string(64, 'x')));
}

TEST(LimitsTest, DefaultsAreValidAndErrorsNameTheField) {
  std::string error;
  EXPECT_TRUE(Limits{}.IsValid(&error)) << error;
  Limits l;
  l.max_cells = 0;
  EXPECT_FALSE(l.IsValid(&error));
  EXPECT_EQ(error, "Limits.max_cells = 0: must be in [1, 4e6] (the IDL bound MAX_CELLS)");
  // No limit may admit messages longer than the IDL's bounds, which are the defaults.
  EXPECT_EQ(Limits{}.max_cells, static_cast<std::int64_t>(msg::MAX_CELLS));
  EXPECT_EQ(Limits{}.max_params, static_cast<std::int64_t>(msg::MAX_PARAMS));
  EXPECT_EQ(Limits{}.max_steps, static_cast<std::int64_t>(msg::MAX_STEPS));
  EXPECT_EQ(Limits{}.max_map_points, static_cast<std::int64_t>(msg::MAX_MAP_POINTS));
  EXPECT_EQ(Limits{}.max_config_bytes, static_cast<std::int64_t>(msg::MAX_CONFIG_BYTES));
  EXPECT_EQ(Limits{}.max_samples_per_step, static_cast<std::int64_t>(msg::MAX_SAMPLES_PER_STEP));
  EXPECT_EQ(Limits{}.max_states_per_task, static_cast<std::int64_t>(msg::MAX_STATES_PER_TASK));
  l = Limits{};
  l.max_params = static_cast<std::int64_t>(msg::MAX_PARAMS) + 1;
  EXPECT_FALSE(l.IsValid(&error));
  EXPECT_EQ(error, "Limits.max_params = 1000001: must be in [1, 1e6] (the IDL bound MAX_PARAMS)");
  l = Limits{};
  l.max_steps = static_cast<std::int64_t>(msg::MAX_STEPS) + 1;
  EXPECT_FALSE(l.IsValid(&error));
  l = Limits{};
  l.max_hidden_layers = 7;  // layer_sizes is bounded to 8 entries in the IDL
  EXPECT_FALSE(l.IsValid(&error));
  EXPECT_NE(error.find("max_hidden_layers"), std::string::npos);
}

}  // namespace
}  // namespace powerflex::idl
