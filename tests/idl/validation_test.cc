// Every Validate* failure path: a valid message is broken in exactly one way and must be
// rejected with a reason naming the field; valid messages must pass (so the failures are due
// to the one change). Hostile content (NaN, negative or huge declared sizes, empty strings,
// mismatched sequences) must be rejected without throwing or crashing.

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <limits>

#include "powerflex/idl/conversion.h"
#include "powerflex/io/digest.h"
#include "test_util.h"

namespace powerflex::idl {
namespace {

using ::testing::HasSubstr;

constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();
constexpr double kInf = std::numeric_limits<double>::infinity();

// Expects rejection whose reason contains `field`.
#define EXPECT_REJECTED(result, field)                                  \
  do {                                                                  \
    const ValidationResult r_ = (result);                               \
    EXPECT_FALSE(r_.ok) << "accepted, expected a failure on " << field; \
    EXPECT_THAT(r_.reason, HasSubstr(field));                           \
  } while (false)

const JobContext kJob{"job-1", 10, Mode::kFlexible, std::string(64, 'c')};

// ----- ModelMsg -------------------------------------------------------------------------------

msg::ModelMsg ValidModel() {
  AdpModelSet set(Mode::kFlexible, 10);
  Mlp net(3, {4, 4});
  net.InitializeNguyenWidrow(3);
  FitSummary fit;
  fit.train_rmse = 0.5;
  set.Set(6, net, fit);
  return ToModelMsg("job-1", set, 6, 5, std::string(64, 'c'));
}

TEST(ValidateModel, ValidPasses) {
  const ValidationResult r = ValidateModelMsg(ValidModel(), kJob, 5);
  EXPECT_TRUE(r.ok) << r.reason;
}

TEST(ValidateModel, UnknownJob) {
  msg::ModelMsg m = ValidModel();
  m.job_id("job-2");
  EXPECT_REJECTED(ValidateModelMsg(m, kJob, 0), "ModelMsg.job_id");
  m.job_id("");
  EXPECT_REJECTED(ValidateModelMsg(m, kJob, 0), "ModelMsg.job_id");
}

TEST(ValidateModel, StepOutOfRange) {
  msg::ModelMsg m = ValidModel();
  m.step(10);  // models exist for 0 .. N-1
  EXPECT_REJECTED(ValidateModelMsg(m, kJob, 0), "ModelMsg.step");
  m.step(-1);
  EXPECT_REJECTED(ValidateModelMsg(m, kJob, 0), "ModelMsg.step");
  m = ValidModel();
  m.steps_total(11);
  EXPECT_REJECTED(ValidateModelMsg(m, kJob, 0), "ModelMsg.steps_total");
}

TEST(ValidateModel, StaleVersion) {
  const msg::ModelMsg m = ValidModel();          // version 5
  EXPECT_TRUE(ValidateModelMsg(m, kJob, 5).ok);  // equal: a re-delivery
  EXPECT_REJECTED(ValidateModelMsg(m, kJob, 6), "ModelMsg.version");
  msg::ModelMsg zero = m;
  zero.version(0);
  EXPECT_REJECTED(ValidateModelMsg(zero, kJob, 0), "ModelMsg.version");
}

TEST(ValidateModel, WrongModeOrDigest) {
  msg::ModelMsg m = ValidModel();
  m.mode(0);
  EXPECT_REJECTED(ValidateModelMsg(m, kJob, 0), "ModelMsg.mode");
  m.mode(7);
  EXPECT_REJECTED(ValidateModelMsg(m, kJob, 0), "ModelMsg.mode");
  m = ValidModel();
  m.config_digest(std::string(64, 'd'));
  EXPECT_REJECTED(ValidateModelMsg(m, kJob, 0), "ModelMsg.config_digest");
  JobContext unchecked = kJob;
  unchecked.config_digest.clear();
  EXPECT_TRUE(ValidateModelMsg(m, unchecked, 0).ok);
}

TEST(ValidateModel, ClampOrLogScaleOfAnotherJobIsRefused) {
  // tests/fuzz/regressions/model_cdr/bad-model-clamp-0.cdr: a model whose clamp_nonnegative
  // (or log_scale_g) differs from the job's passed, and ApplyModelMsg into the job's set then
  // threw out of the worker's intake. Whatever the context with the job's clamp and scale
  // accepts must fit the job's set.
  JobContext job = kJob;
  job.clamp_nonnegative = true;  // ValidModel's set: AdpModelSet's defaults (true, 0.0)
  job.log_scale_g = 0.0;
  auto fits_job_set = [&](const msg::ModelMsg& m) {
    AdpModelSet set(job.mode, job.steps, *job.clamp_nonnegative, *job.log_scale_g);
    ApplyModelMsg(m, &set);  // throws std::invalid_argument when it does not fit
    return set.Has(m.step());
  };
  const msg::ModelMsg valid = ValidModel();
  ASSERT_TRUE(ValidateModelMsg(valid, job, 0).ok);
  EXPECT_TRUE(fits_job_set(valid));

  msg::ModelMsg flipped = valid;
  flipped.clamp_nonnegative(false);
  EXPECT_REJECTED(ValidateModelMsg(flipped, job, 0), "ModelMsg.clamp_nonnegative");
  EXPECT_THROW(fits_job_set(flipped), std::invalid_argument);  // why it must be refused
  msg::ModelMsg scaled = valid;
  scaled.log_scale_g(1.0);
  EXPECT_REJECTED(ValidateModelMsg(scaled, job, 0), "ModelMsg.log_scale_g");
  EXPECT_THROW(fits_job_set(scaled), std::invalid_argument);

  // A context without them (as built by hand before) does not check them.
  EXPECT_TRUE(ValidateModelMsg(flipped, kJob, 0).ok);
}

TEST(ValidateModel, JobContentContextCarriesClampAndLogScale) {
  JobContent content;
  content.config.adp.clamp_nonnegative = false;
  content.config.adp.target_log_scale_g = 2.5;
  const JobContext c = content.Context();
  ASSERT_TRUE(c.clamp_nonnegative.has_value() && c.log_scale_g.has_value());
  EXPECT_FALSE(*c.clamp_nonnegative);
  EXPECT_EQ(*c.log_scale_g, 2.5);
}

TEST(ValidateModel, WrongParamCount) {
  msg::ModelMsg m = ValidModel();
  m.params().pop_back();
  EXPECT_REJECTED(ValidateModelMsg(m, kJob, 0), "ModelMsg.params.size()");
  m = ValidModel();
  m.layer_sizes()[1] = 5;  // now implies more parameters than sent
  EXPECT_REJECTED(ValidateModelMsg(m, kJob, 0), "ModelMsg.params.size()");
}

TEST(ValidateModel, BadLayerSizes) {
  msg::ModelMsg m = ValidModel();
  m.layer_sizes()[0] = 1;  // a fixed-mode input count in a flexible job
  EXPECT_REJECTED(ValidateModelMsg(m, kJob, 0), "ModelMsg.layer_sizes[0]");
  m = ValidModel();
  m.layer_sizes().back() = 2;
  EXPECT_REJECTED(ValidateModelMsg(m, kJob, 0), "ModelMsg.layer_sizes[last]");
  m = ValidModel();
  m.layer_sizes()[1] = -4;
  EXPECT_REJECTED(ValidateModelMsg(m, kJob, 0), "ModelMsg.layer_sizes[1]");
  m = ValidModel();
  m.layer_sizes()[1] = 257;  // wider than Limits::max_layer_width
  EXPECT_REJECTED(ValidateModelMsg(m, kJob, 0), "ModelMsg.layer_sizes[1]");
  m = ValidModel();
  m.layer_sizes() = {3, 4, 4, 4, 4, 4, 1};  // 5 hidden layers > 4
  EXPECT_REJECTED(ValidateModelMsg(m, kJob, 0), "ModelMsg.layer_sizes.size()");
  m.layer_sizes().clear();
  EXPECT_REJECTED(ValidateModelMsg(m, kJob, 0), "ModelMsg.layer_sizes.size()");
}

TEST(ValidateModel, HostileHugeLayerSizesDoNotOverflow) {
  msg::ModelMsg m = ValidModel();
  Limits wide;
  wide.max_layer_width = 100000;
  wide.max_hidden_layers = 6;
  // 6 layers of 1e5: 5e10 parameters would overflow 32 bits; the limit rejects it.
  m.layer_sizes() = {3, 100000, 100000, 100000, 100000, 100000, 100000, 1};
  EXPECT_REJECTED(ValidateModelMsg(m, kJob, 0, wide), "parameters");
  m.layer_sizes() = {3, std::numeric_limits<std::int32_t>::max(), 1};
  EXPECT_REJECTED(ValidateModelMsg(m, kJob, 0), "ModelMsg.layer_sizes[1]");
}

TEST(ValidateModel, NonFiniteValues) {
  msg::ModelMsg m = ValidModel();
  m.params()[7] = kNaN;
  EXPECT_REJECTED(ValidateModelMsg(m, kJob, 0), "ModelMsg.params[7]");
  m = ValidModel();
  m.params()[0] = kInf;
  EXPECT_REJECTED(ValidateModelMsg(m, kJob, 0), "ModelMsg.params[0]");
  m = ValidModel();
  m.input_scale()[2] = 0.0;
  EXPECT_REJECTED(ValidateModelMsg(m, kJob, 0), "ModelMsg.input_scale[2]");
  m = ValidModel();
  m.input_offset()[1] = kNaN;
  EXPECT_REJECTED(ValidateModelMsg(m, kJob, 0), "ModelMsg.input_offset[1]");
  m = ValidModel();
  m.input_offset().pop_back();
  EXPECT_REJECTED(ValidateModelMsg(m, kJob, 0), "ModelMsg.input_offset.size()");
  m = ValidModel();
  m.output_scale(0.0);
  EXPECT_REJECTED(ValidateModelMsg(m, kJob, 0), "ModelMsg.output_scale");
  m = ValidModel();
  m.output_offset(kNaN);
  EXPECT_REJECTED(ValidateModelMsg(m, kJob, 0), "ModelMsg.output_offset");
  m = ValidModel();
  m.log_scale_g(-1.0);
  EXPECT_REJECTED(ValidateModelMsg(m, kJob, 0), "ModelMsg.log_scale_g");
  m = ValidModel();
  m.fit_train_rmse(-0.5);
  EXPECT_REJECTED(ValidateModelMsg(m, kJob, 0), "ModelMsg.fit_train_rmse");
  m = ValidModel();
  m.fit_alpha(kInf);
  EXPECT_REJECTED(ValidateModelMsg(m, kJob, 0), "fit_alpha");
  m = ValidModel();
  m.fit_termination("converged");
  EXPECT_REJECTED(ValidateModelMsg(m, kJob, 0), "ModelMsg.fit_termination");
  m = ValidModel();
  m.fit_iterations(-1);
  EXPECT_REJECTED(ValidateModelMsg(m, kJob, 0), "ModelMsg.fit_iterations");
}

TEST(ValidateModel, FromModelMsgThrowsInsteadOfTrusting) {
  msg::ModelMsg m = ValidModel();
  m.params().resize(3);
  EXPECT_THROW(FromModelMsg(m), std::invalid_argument);
}

// ----- ReachLayerMsg --------------------------------------------------------------------------

msg::ReachLayerMsg ValidReach() {
  msg::ReachLayerMsg m;
  m.job_id("job-1");
  m.step(10);  // R(N) exists
  m.nx(4);
  m.nv(3);
  m.dx_lo_m(-3.5);
  m.dv_lo_mps(-2.5);
  m.cell_dx_m(0.05);
  m.cell_dv_mps(0.05);
  m.soc_lo(std::vector<float>(12, 0.55f));
  m.soc_hi(std::vector<float>(12, 0.65f));
  return m;
}

TEST(ValidateReach, ValidPasses) {
  const ValidationResult r = ValidateReachLayerMsg(ValidReach(), kJob);
  EXPECT_TRUE(r.ok) << r.reason;
}

TEST(ValidateReach, UnknownJobAndStepOutOfRange) {
  msg::ReachLayerMsg m = ValidReach();
  m.job_id("other");
  EXPECT_REJECTED(ValidateReachLayerMsg(m, kJob), "ReachLayerMsg.job_id");
  m = ValidReach();
  m.step(11);
  EXPECT_REJECTED(ValidateReachLayerMsg(m, kJob), "ReachLayerMsg.step");
  m.step(-1);
  EXPECT_REJECTED(ValidateReachLayerMsg(m, kJob), "ReachLayerMsg.step");
}

TEST(ValidateReach, WrongSizes) {
  msg::ReachLayerMsg m = ValidReach();
  m.soc_lo().pop_back();
  EXPECT_REJECTED(ValidateReachLayerMsg(m, kJob), "ReachLayerMsg.soc_lo.size()");
  m = ValidReach();
  m.soc_hi().push_back(0.6f);
  EXPECT_REJECTED(ValidateReachLayerMsg(m, kJob), "ReachLayerMsg.soc_hi.size()");
  m = ValidReach();
  m.nx(0);
  EXPECT_REJECTED(ValidateReachLayerMsg(m, kJob), "ReachLayerMsg.nx/nv");
  m.nx(-4);
  EXPECT_REJECTED(ValidateReachLayerMsg(m, kJob), "ReachLayerMsg.nx/nv");
  JobContext fixed = kJob;
  fixed.mode = Mode::kFixed;
  EXPECT_REJECTED(ValidateReachLayerMsg(ValidReach(), fixed), "fixed mode");
}

TEST(ValidateReach, HostileHugeDeclaredSize) {
  msg::ReachLayerMsg m = ValidReach();
  // 2^31-1 squared overflows 32 and nearly 64 bits if multiplied carelessly.
  m.nx(std::numeric_limits<std::int32_t>::max());
  m.nv(std::numeric_limits<std::int32_t>::max());
  EXPECT_REJECTED(ValidateReachLayerMsg(m, kJob), "ReachLayerMsg.nx * nv");
  EXPECT_THROW(FromReachLayerMsg(m), std::invalid_argument);
}

TEST(ValidateReach, NonFiniteValues) {
  msg::ReachLayerMsg m = ValidReach();
  m.soc_hi()[5] = std::numeric_limits<float>::quiet_NaN();
  EXPECT_REJECTED(ValidateReachLayerMsg(m, kJob), "ReachLayerMsg.soc_hi[5]");
  m = ValidReach();
  m.cell_dx_m(0.0);
  EXPECT_REJECTED(ValidateReachLayerMsg(m, kJob), "ReachLayerMsg.cell_dx_m");
  m = ValidReach();
  m.dv_lo_mps(kNaN);
  EXPECT_REJECTED(ValidateReachLayerMsg(m, kJob), "dv_lo_mps");
}

TEST(ValidateReach, GridMustMatchTheJobsGrid) {
  ReachGrid grid;
  grid.nx = 4;
  grid.nv = 3;
  grid.dx_lo_m = -3.5;
  grid.dv_lo_mps = -2.5;
  grid.cell_dx_m = 0.05;
  grid.cell_dv_mps = 0.05;
  EXPECT_TRUE(ValidateReachLayerMsg(ValidReach(), kJob, Limits{}, &grid).ok);
  grid.cell_dv_mps = 0.1;
  EXPECT_REJECTED(ValidateReachLayerMsg(ValidReach(), kJob, Limits{}, &grid), "grid");
}

// ----- TaskMsg --------------------------------------------------------------------------------

msg::TaskMsg ValidTask() {
  return ToTaskMsg("job-1", 3, 17, 0, "worker-1", 100, Eigen::Matrix3Xd::Constant(3, 5, 0.6));
}

TEST(ValidateTask, ValidPasses) {
  const ValidationResult r = ValidateTaskMsg(ValidTask(), kJob, "worker-1");
  EXPECT_TRUE(r.ok) << r.reason;
  EXPECT_TRUE(ValidateTaskMsg(ValidTask(), kJob, "").ok);
}

TEST(ValidateTask, WrongSizes) {
  msg::TaskMsg m = ValidTask();
  m.states().pop_back();
  EXPECT_REJECTED(ValidateTaskMsg(m, kJob, "worker-1"),
                  "TaskMsg.states.size(): 14, expected 3 * count = 15");
  m = ValidTask();
  m.count(6);
  EXPECT_REJECTED(ValidateTaskMsg(m, kJob, "worker-1"), "TaskMsg.states.size()");
}

TEST(ValidateTask, NegativeAndOversizeCount) {
  msg::TaskMsg m = ValidTask();
  m.count(-5);
  EXPECT_REJECTED(ValidateTaskMsg(m, kJob, "worker-1"), "TaskMsg.count");
  m.count(0);
  EXPECT_REJECTED(ValidateTaskMsg(m, kJob, "worker-1"), "TaskMsg.count");
  Limits small;
  small.max_states_per_task = 4;
  EXPECT_REJECTED(ValidateTaskMsg(ValidTask(), kJob, "worker-1", small), "TaskMsg.count");
  // A huge declared count with an empty sequence: rejected without touching memory.
  m.count(std::numeric_limits<std::int32_t>::max());
  m.states().clear();
  EXPECT_REJECTED(ValidateTaskMsg(m, kJob, "worker-1"), "TaskMsg.count");
  EXPECT_THROW(FromTaskMsg(m), std::invalid_argument);
  m.count(-1);
  EXPECT_THROW(FromTaskMsg(m), std::invalid_argument);
}

TEST(ValidateTask, SampleIndexRange) {
  msg::TaskMsg m = ValidTask();
  m.first_sample(-1);
  EXPECT_REJECTED(ValidateTaskMsg(m, kJob, "worker-1"), "TaskMsg.first_sample");
  m.first_sample(std::numeric_limits<std::int64_t>::max());  // first + count would overflow
  EXPECT_REJECTED(ValidateTaskMsg(m, kJob, "worker-1"), "TaskMsg.first_sample");
}

TEST(ValidateTask, NaNState) {
  msg::TaskMsg m = ValidTask();
  m.states()[8] = kNaN;
  EXPECT_REJECTED(ValidateTaskMsg(m, kJob, "worker-1"), "TaskMsg.states[8]");
}

TEST(ValidateTask, UnknownJobWrongWorkerStepOutOfRange) {
  msg::TaskMsg m = ValidTask();
  m.job_id("");
  EXPECT_REJECTED(ValidateTaskMsg(m, kJob, "worker-1"), "TaskMsg.job_id");
  m = ValidTask();
  EXPECT_REJECTED(ValidateTaskMsg(m, kJob, "worker-2"), "TaskMsg.worker_id");
  m.worker_id("");
  EXPECT_REJECTED(ValidateTaskMsg(m, kJob, ""), "TaskMsg.worker_id");
  m = ValidTask();
  m.step(10);  // tasks are for steps 0 .. N-1
  EXPECT_REJECTED(ValidateTaskMsg(m, kJob, "worker-1"), "TaskMsg.step");
}

msg::TaskMsg ValidFitTask() {
  Eigen::VectorXd targets = Eigen::VectorXd::Constant(5, 2.0);
  targets(1) = kNaN;
  std::vector<TargetStatus> status(5, TargetStatus::kOk);
  status[1] = TargetStatus::kNoAdmissibleInput;
  return ToFitTaskMsg("job-1", 3, 40, 0, "worker-1", 2, Eigen::Matrix3Xd::Constant(3, 5, 0.6),
                      targets, status);
}

TEST(ValidateFitTask, ValidPasses) {
  const ValidationResult r = ValidateTaskMsg(ValidFitTask(), kJob, "worker-1");
  EXPECT_TRUE(r.ok) << r.reason;
  EXPECT_EQ(ValidFitTask().kind(), kTaskFit);
  EXPECT_EQ(ValidTask().kind(), kTaskTargets);
}

TEST(ValidateFitTask, KindMemberAndSequencesMustAgree) {
  msg::TaskMsg m = ValidFitTask();
  m.kind(2);
  EXPECT_REJECTED(ValidateTaskMsg(m, kJob, "worker-1"), "TaskMsg.kind: 2, expected 0 (targets) or 1 (fit)");
  m = ValidFitTask();
  m.member(-1);
  EXPECT_REJECTED(ValidateTaskMsg(m, kJob, "worker-1"), "TaskMsg.member: -1");
  m.member(16);  // Limits.max_ensemble_members = 16 (AdpOptions allows 16 members, 0..15)
  EXPECT_REJECTED(ValidateTaskMsg(m, kJob, "worker-1"), "TaskMsg.member: 16");
  m = ValidFitTask();
  m.targets().pop_back();
  EXPECT_REJECTED(ValidateTaskMsg(m, kJob, "worker-1"), "TaskMsg.targets.size(): 4, expected count = 5");
  m = ValidFitTask();
  m.sample_status().push_back(0);
  EXPECT_REJECTED(ValidateTaskMsg(m, kJob, "worker-1"), "TaskMsg.sample_status.size(): 6");
  m = ValidFitTask();
  m.sample_status()[3] = 3;
  EXPECT_REJECTED(ValidateTaskMsg(m, kJob, "worker-1"), "TaskMsg.sample_status[3] = 3");
  m = ValidFitTask();
  m.targets()[0] = kInf;  // status ok needs a finite target; index 1 (no input) may be NaN
  EXPECT_REJECTED(ValidateTaskMsg(m, kJob, "worker-1"), "TaskMsg.targets (status ok)[0]");
  m = ValidFitTask();
  m.first_sample(5);  // a fit task holds the whole step
  EXPECT_REJECTED(ValidateTaskMsg(m, kJob, "worker-1"), "TaskMsg.first_sample: 5, expected 0 for a fit task");
  // A targets task carries no fit payload.
  m = ValidTask();
  m.member(1);
  EXPECT_REJECTED(ValidateTaskMsg(m, kJob, "worker-1"), "TaskMsg.member: 1, expected 0 for a targets task");
  m = ValidTask();
  m.targets().push_back(1.0);
  EXPECT_REJECTED(ValidateTaskMsg(m, kJob, "worker-1"), "expected 0 for a targets task");
}

TEST(ValidateFitTask, CountIsBoundedBySamplesPerStepNotStatesPerTask) {
  Limits limits;
  limits.max_states_per_task = 4;  // a targets task of 5 states is too big ...
  EXPECT_REJECTED(ValidateTaskMsg(ValidTask(), kJob, "worker-1", limits), "TaskMsg.count");
  // ... a fit task holds all samples of the step: bounded by max_samples_per_step.
  EXPECT_TRUE(ValidateTaskMsg(ValidFitTask(), kJob, "worker-1", limits).ok);
  limits.max_samples_per_step = 4;
  EXPECT_REJECTED(ValidateTaskMsg(ValidFitTask(), kJob, "worker-1", limits),
                  "TaskMsg.count: 5, expected [1, 4] for a fit task");
  msg::TaskMsg m = ValidFitTask();
  m.count(std::numeric_limits<std::int32_t>::max());  // huge declared count, short sequences
  EXPECT_REJECTED(ValidateTaskMsg(m, kJob, "worker-1"), "TaskMsg.count");
  EXPECT_THROW(FromFitTaskMsg(m), std::invalid_argument);
  EXPECT_THROW(FromFitTaskMsg(ValidTask()), std::invalid_argument);
}

// ----- ResultMsg ------------------------------------------------------------------------------

msg::ResultMsg ValidResult(const msg::TaskMsg& task) {
  Eigen::VectorXd targets = Eigen::VectorXd::Constant(5, 3.0);
  targets(2) = kNaN;
  std::vector<TargetStatus> status(5, TargetStatus::kOk);
  status[2] = TargetStatus::kNonFinite;
  return ToResultMsg(task, "worker-1", targets, std::vector<Input>(5, Input{100.0, 10.0}), status,
                     0.1);
}

TEST(ValidateResult, ValidPasses) {
  const msg::TaskMsg task = ValidTask();
  const ValidationResult r = ValidateResultMsg(ValidResult(task), kJob, task);
  EXPECT_TRUE(r.ok) << r.reason;
}

TEST(ValidateResult, DoesNotMatchTheIssuedTask) {
  const msg::TaskMsg task = ValidTask();
  msg::ResultMsg m = ValidResult(task);
  m.task_id(18);
  EXPECT_REJECTED(ValidateResultMsg(m, kJob, task), "ResultMsg.task_id");
  m = ValidResult(task);
  m.first_sample(101);
  EXPECT_REJECTED(ValidateResultMsg(m, kJob, task), "ResultMsg.first_sample");
  m = ValidResult(task);
  m.step(4);
  EXPECT_REJECTED(ValidateResultMsg(m, kJob, task), "ResultMsg.step");
  m = ValidResult(task);
  m.attempt(1);  // the task was only sent once (attempt 0)
  EXPECT_REJECTED(ValidateResultMsg(m, kJob, task), "ResultMsg.attempt");
  m = ValidResult(task);
  m.job_id("job-2");
  EXPECT_REJECTED(ValidateResultMsg(m, kJob, task), "ResultMsg.job_id");
  m = ValidResult(task);
  m.worker_id("");
  EXPECT_REJECTED(ValidateResultMsg(m, kJob, task), "ResultMsg.worker_id");
}

TEST(ValidateResult, OlderAttemptIsAccepted) {
  msg::TaskMsg reassigned = ValidTask();
  reassigned.attempt(2);
  EXPECT_TRUE(ValidateResultMsg(ValidResult(ValidTask()), kJob, reassigned).ok);
}

TEST(ValidateResult, MismatchedSequences) {
  const msg::TaskMsg task = ValidTask();
  msg::ResultMsg m = ValidResult(task);
  m.targets().pop_back();
  EXPECT_REJECTED(ValidateResultMsg(m, kJob, task), "ResultMsg.targets.size()");
  m = ValidResult(task);
  m.argmin_dT().push_back(0.0);
  EXPECT_REJECTED(ValidateResultMsg(m, kJob, task), "ResultMsg.argmin_dT.size()");
  m = ValidResult(task);
  m.sample_status().clear();
  EXPECT_REJECTED(ValidateResultMsg(m, kJob, task), "ResultMsg.sample_status.size()");
  m = ValidResult(task);
  m.sample_status()[1] = 9;
  EXPECT_REJECTED(ValidateResultMsg(m, kJob, task), "ResultMsg.sample_status[1]");
}

TEST(ValidateResult, NonFiniteValues) {
  const msg::TaskMsg task = ValidTask();
  msg::ResultMsg m = ValidResult(task);
  m.targets()[0] = kInf;  // status ok must have a finite target
  EXPECT_REJECTED(ValidateResultMsg(m, kJob, task), "ResultMsg.targets (status ok)[0]");
  m = ValidResult(task);
  m.argmin_w_e()[4] = kNaN;
  EXPECT_REJECTED(ValidateResultMsg(m, kJob, task), "ResultMsg.argmin_w_e[4]");
  m = ValidResult(task);
  m.compute_s(kNaN);
  EXPECT_REJECTED(ValidateResultMsg(m, kJob, task), "ResultMsg.compute_s");
  m.compute_s(-1.0);
  EXPECT_REJECTED(ValidateResultMsg(m, kJob, task), "ResultMsg.compute_s");
}

// ----- JobSpec --------------------------------------------------------------------------------

msg::JobSpec ValidJob() {
  ProblemConfig config;
  return ToJobSpec("job-1", 2, config, test::MakeCycle({0.0, 1.0, 2.0, 1.0}), test::PriusEngine(),
                   Mode::kFixed);
}

TEST(ValidateJob, ValidPasses) {
  const ValidationResult r = ValidateJobSpec(ValidJob(), "job-1", 2);
  EXPECT_TRUE(r.ok) << r.reason;
  EXPECT_TRUE(ValidateJobSpec(ValidJob(), "", 0).ok);  // any well-formed job id
}

TEST(ValidateJob, UnknownJobAndStaleEpoch) {
  EXPECT_REJECTED(ValidateJobSpec(ValidJob(), "job-2", 0), "JobSpec.job_id");
  EXPECT_REJECTED(ValidateJobSpec(ValidJob(), "job-1", 3), "JobSpec.epoch");
  msg::JobSpec m = ValidJob();
  m.job_id("");
  EXPECT_REJECTED(ValidateJobSpec(m, "", 0), "JobSpec.job_id");
}

TEST(ValidateJob, DigestsMustMatchTheContent) {
  msg::JobSpec m = ValidJob();
  // The same text with one value changed: still a valid config, but not the digested one.
  std::string toml = ConfigToml(m);
  const std::size_t at = toml.find("mass_kg = 1350");
  ASSERT_NE(at, std::string::npos) << toml;
  toml.replace(at, 14, "mass_kg = 1351");
  SetConfigToml(m, toml);
  EXPECT_REJECTED(ValidateJobSpec(m, "job-1", 0), "JobSpec.config_digest");
  m = ValidJob();
  m.cycle_speeds_mps()[2] = 2.5;
  EXPECT_REJECTED(ValidateJobSpec(m, "job-1", 0), "JobSpec.cycle_digest");
}

// A job whose engine map passes EngineMapData::Validate but from which no VehicleModel can be
// built (the full-load torque near zero at one speed: fewer than two feasible torques there) is
// refused, not thrown where a receiver takes it (found by fuzz/job_spec_cdr).
TEST(ValidateJob, JobWithoutAVehicleModelIsRefused) {
  msg::JobSpec m = ValidJob();
  ASSERT_GE(m.full_load_torque_Nm().size(), 2u);
  m.full_load_torque_Nm()[m.full_load_torque_Nm().size() - 1] = 1e-76;
  EXPECT_REJECTED(ValidateJobSpec(m, "job-1", 0), "no vehicle model can be built");
}

TEST(ValidateJob, BadConfigText) {
  msg::JobSpec m = ValidJob();
  SetConfigToml(m, "this is = = not toml");
  const ValidationResult r = ValidateJobSpec(m, "job-1", 0);
  EXPECT_FALSE(r.ok);
  EXPECT_THAT(r.reason, HasSubstr("JobSpec.config_toml"));
  SetConfigToml(m, "");
  EXPECT_REJECTED(ValidateJobSpec(m, "job-1", 0), "JobSpec.config_toml");
  Limits tiny;
  tiny.max_config_bytes = 10;
  EXPECT_REJECTED(ValidateJobSpec(ValidJob(), "job-1", 0, tiny), "JobSpec.config_toml.size()");
  EXPECT_THROW(FromJobSpec(m), std::invalid_argument);
}

TEST(ValidateJob, StepsOutOfRangeAndWrongSizes) {
  msg::JobSpec m = ValidJob();
  m.steps(0);
  EXPECT_REJECTED(ValidateJobSpec(m, "job-1", 0), "JobSpec.steps");
  m.steps(1000001);
  EXPECT_REJECTED(ValidateJobSpec(m, "job-1", 0), "JobSpec.steps");
  m = ValidJob();
  m.steps(4);  // the cycle has 4 samples = 3 steps
  EXPECT_REJECTED(ValidateJobSpec(m, "job-1", 0), "JobSpec.cycle_speeds_mps.size()");
  m = ValidJob();
  m.map_fuel_g_s().pop_back();
  EXPECT_REJECTED(ValidateJobSpec(m, "job-1", 0), "JobSpec.map_fuel_g_s.size()");
  m = ValidJob();
  m.map_torque_Nm() = {1.0};  // and the fuel grid then has the wrong size too
  EXPECT_FALSE(ValidateJobSpec(m, "job-1", 0).ok);
}

TEST(ValidateJob, NonFiniteAndOutOfRangeValues) {
  msg::JobSpec m = ValidJob();
  m.cycle_speeds_mps()[1] = kNaN;
  EXPECT_REJECTED(ValidateJobSpec(m, "job-1", 0), "JobSpec.cycle_speeds_mps[1]");
  m = ValidJob();
  m.cycle_speeds_mps()[1] = -1.0;
  EXPECT_REJECTED(ValidateJobSpec(m, "job-1", 0), "JobSpec.cycle_speeds_mps[1]");
  // The time step travels once, in the config: the received cycle is at the config's step, so
  // a sender's cycle of another step does not match its own digest.
  const msg::JobSpec two_s = ToJobSpec("job-1", 2, ProblemConfig{},
                                       test::MakeCycle({0.0, 1.0, 2.0, 1.0}, 2.0),
                                       test::PriusEngine(), Mode::kFixed);
  EXPECT_REJECTED(ValidateJobSpec(two_s, "job-1", 0), "JobSpec.cycle_digest");
  m = ValidJob();
  m.mode(2);
  EXPECT_REJECTED(ValidateJobSpec(m, "job-1", 0), "JobSpec.mode");
  m = ValidJob();
  m.map_fuel_g_s()[3] = kNaN;  // EngineMapData::Validate's own check
  EXPECT_REJECTED(ValidateJobSpec(m, "job-1", 0), "JobSpec engine map");
}

TEST(ValidateJob, HostileHugeMapDeclaration) {
  msg::JobSpec m = ValidJob();
  Limits small;
  small.max_map_points = 100;
  EXPECT_REJECTED(ValidateJobSpec(m, "job-1", 0, small), "JobSpec engine map");
}

// ----- Status messages ------------------------------------------------------------------------

msg::WorkerStatusMsg ValidStatus() {
  msg::WorkerStatusMsg m;
  m.worker_id("worker-1");
  m.threads(2);
  m.state(kWorkerBusy);
  m.in_flight(3);
  m.tasks_done(10);
  m.job_id("job-1");
  return m;
}

TEST(ValidateWorkerStatus, Paths) {
  EXPECT_TRUE(ValidateWorkerStatusMsg(ValidStatus()).ok);
  msg::WorkerStatusMsg m = ValidStatus();
  m.job_id("");
  EXPECT_TRUE(ValidateWorkerStatusMsg(m).ok);  // idle between jobs
  m = ValidStatus();
  m.worker_id("");
  EXPECT_REJECTED(ValidateWorkerStatusMsg(m), "WorkerStatusMsg.worker_id");
  m = ValidStatus();
  m.threads(0);
  EXPECT_REJECTED(ValidateWorkerStatusMsg(m), "WorkerStatusMsg.threads");
  m = ValidStatus();
  m.state("sleeping");
  EXPECT_REJECTED(ValidateWorkerStatusMsg(m), "WorkerStatusMsg.state");
  m = ValidStatus();
  m.in_flight(-1);
  EXPECT_REJECTED(ValidateWorkerStatusMsg(m), "WorkerStatusMsg.in_flight");
}

msg::JobProgressMsg ValidProgress() {
  msg::JobProgressMsg m;
  m.job_id("job-1");
  m.step(4);
  m.steps_total(10);
  m.tasks_done(3);
  m.tasks_total(8);
  m.workers(2);
  m.last_fit_rmse(kNaN);
  m.eta_s(12.5);
  m.state(kJobTraining);
  return m;
}

TEST(ValidateJobProgress, Paths) {
  EXPECT_TRUE(ValidateJobProgressMsg(ValidProgress(), "job-1").ok);
  EXPECT_REJECTED(ValidateJobProgressMsg(ValidProgress(), "job-9"), "JobProgressMsg.job_id");
  msg::JobProgressMsg m = ValidProgress();
  m.step(11);
  EXPECT_REJECTED(ValidateJobProgressMsg(m, "job-1"), "JobProgressMsg.step");
  m = ValidProgress();
  m.tasks_done(9);
  EXPECT_REJECTED(ValidateJobProgressMsg(m, "job-1"), "JobProgressMsg.tasks_done");
  m = ValidProgress();
  m.eta_s(-kInf);
  EXPECT_REJECTED(ValidateJobProgressMsg(m, "job-1"), "JobProgressMsg.eta_s");
  m = ValidProgress();
  m.state("");
  EXPECT_REJECTED(ValidateJobProgressMsg(m, "job-1"), "JobProgressMsg.state");
  m = ValidProgress();
  m.steps_total(0);
  EXPECT_REJECTED(ValidateJobProgressMsg(m, "job-1"), "JobProgressMsg.steps_total");
}

// An ensemble is stored as one network of K times the widths: the job's limits count that
// network, [8, 8] x 2 = [16, 16]: 16 * 4 + 16 * 17 + 17 = 353 parameters.
TEST(JobLimitsTest, EnsembleCountsTheStoredNetwork) {
  ProblemConfig config;
  Limits limits;
  limits.max_params = 113;  // [8, 8] with 3 inputs: 8 * 4 + 8 * 9 + 9
  EXPECT_TRUE(CheckJobWithinLimits(config, 60, 100, limits)) << CheckJobWithinLimits(config, 60, 100, limits).reason;
  config.adp.ensemble_size = 2;
  const ValidationResult r = CheckJobWithinLimits(config, 60, 100, limits);
  EXPECT_FALSE(r);
  EXPECT_EQ(r.reason,
            "network parameters (from adp.hidden_layers and adp.ensemble_size) = 353 exceeds "
            "Limits.max_params = 113");
  limits.max_params = 353;
  limits.max_layer_width = 15;
  EXPECT_THAT(CheckJobWithinLimits(config, 60, 100, limits).reason,
              HasSubstr("adp.hidden_layers[0] * adp.ensemble_size = 16 exceeds Limits.max_layer_width = 15"));
}

// ----- ResultMsg of a fit task ----------------------------------------------------------------

msg::ResultMsg ValidFitResult(const msg::TaskMsg& task) {
  FitSummary fit;
  fit.iterations = 12;
  fit.termination = FitSummary::Termination::kRmseStall;
  fit.train_rmse = 0.01;
  fit.holdout_rmse = 0.02;
  fit.effective_params = 20.5;
  fit.alpha = 0.1;
  fit.beta = 300.0;
  return ToFitResultMsg(task, "worker-1", Eigen::VectorXd::LinSpaced(33, -1.0, 1.0), fit, 0.4);
}

TEST(ValidateFitResult, ValidPassesAndDecodesExactly) {
  const msg::TaskMsg task = ValidFitTask();
  const msg::ResultMsg m = ValidFitResult(task);
  const ValidationResult r = ValidateResultMsg(m, kJob, task);
  ASSERT_TRUE(r.ok) << r.reason;
  const FitResult f = FromFitResultMsg(m);
  EXPECT_EQ(f.member, 2);
  EXPECT_EQ(f.params, Eigen::VectorXd::LinSpaced(33, -1.0, 1.0));
  EXPECT_EQ(f.fit.iterations, 12);
  EXPECT_EQ(f.fit.termination, FitSummary::Termination::kRmseStall);
  EXPECT_EQ(f.fit.train_rmse, 0.01);
  EXPECT_EQ(f.fit.holdout_rmse, 0.02);
  EXPECT_EQ(f.fit.effective_params, 20.5);
  EXPECT_EQ(f.fit.alpha, 0.1);
  EXPECT_EQ(f.fit.beta, 300.0);
  EXPECT_EQ(f.compute_s, 0.4);
  EXPECT_THROW(ToFitResultMsg(ValidTask(), "worker-1", f.params, f.fit, 0.0), std::invalid_argument);
  EXPECT_THROW(FromResultMsg(m), std::invalid_argument);  // no targets in it
}

TEST(ValidateFitResult, KindMemberParamsAndSummaryAreChecked) {
  const msg::TaskMsg task = ValidFitTask();
  msg::ResultMsg m = ValidFitResult(task);
  m.kind(kTaskTargets);
  EXPECT_REJECTED(ValidateResultMsg(m, kJob, task), "ResultMsg.kind: 0, expected the task's kind 1");
  m = ValidFitResult(task);
  m.member(0);
  EXPECT_REJECTED(ValidateResultMsg(m, kJob, task), "ResultMsg.member: 0, expected the task's 2");
  m = ValidFitResult(task);
  m.params().clear();
  EXPECT_REJECTED(ValidateResultMsg(m, kJob, task), "ResultMsg.params.size(): 0");
  m = ValidFitResult(task);
  m.params()[7] = kNaN;
  EXPECT_REJECTED(ValidateResultMsg(m, kJob, task), "ResultMsg.params[7]");
  Limits small;
  small.max_params = 32;
  EXPECT_REJECTED(ValidateResultMsg(ValidFitResult(task), kJob, task, small),
                  "ResultMsg.params.size(): 33, expected [1, Limits.max_params = 32]");
  m = ValidFitResult(task);
  m.fit_termination("bored");
  EXPECT_REJECTED(ValidateResultMsg(m, kJob, task), "ResultMsg.fit_termination: 'bored'");
  m = ValidFitResult(task);
  m.fit_train_rmse(-1.0);
  EXPECT_REJECTED(ValidateResultMsg(m, kJob, task), "ResultMsg.fit_train_rmse");
  m = ValidFitResult(task);
  m.fit_iterations(-3);
  EXPECT_REJECTED(ValidateResultMsg(m, kJob, task), "ResultMsg.fit_iterations: -3");
  m = ValidFitResult(task);
  m.targets().push_back(1.0);
  EXPECT_REJECTED(ValidateResultMsg(m, kJob, task), "expected 0 for a fit task");
  // A targets result with parameters in it.
  const msg::TaskMsg targets_task = ValidTask();
  m = ValidResult(targets_task);
  m.params().push_back(1.0);
  EXPECT_REJECTED(ValidateResultMsg(m, kJob, targets_task), "ResultMsg.params.size(): 1, expected 0");
  // An error answer to a fit task is valid and not decoded.
  const msg::ResultMsg err = ToErrorResultMsg(task, "worker-1", kResultComputeError, "no", 0.0);
  EXPECT_TRUE(ValidateResultMsg(err, kJob, task).ok);
  EXPECT_EQ(err.kind(), kTaskFit);
  EXPECT_EQ(err.member(), 2);
  EXPECT_THROW(FromFitResultMsg(err), std::invalid_argument);
}

// ----- JobRequestMsg ---------------------------------------------------------------------------

msg::JobRequestMsg ValidSubmit() {
  return ToSubmitRequest(5, "client-1", "job-9", ProblemConfig{},
                         test::MakeCycle({0.0, 1.0, 2.0, 1.0}), test::PriusEngine(), Mode::kFixed);
}

TEST(ValidateJobRequest, ASubmitCarriesTheWholeJobAndACancelOnlyItsId) {
  JobRequest r;
  const ValidationResult v = ValidateJobRequestMsg(ValidSubmit(), Limits{}, &r);
  ASSERT_TRUE(v.ok) << v.reason;
  EXPECT_EQ(r.job_id, "job-9");
  EXPECT_EQ(r.request_id, 5u);
  EXPECT_EQ(r.action, kRequestSubmit);
  EXPECT_EQ(r.requester, "client-1");
  EXPECT_EQ(r.job.job_id, "job-9");
  EXPECT_EQ(r.job.steps, 3);
  EXPECT_EQ(r.job.mode, Mode::kFixed);
  const msg::JobRequestMsg cancel = ToCancelRequest(6, "", "job-9");
  ASSERT_TRUE(ValidateJobRequestMsg(cancel, Limits{}, &r).ok);
  EXPECT_EQ(r.action, kRequestCancel);
  EXPECT_THROW(ToCancelRequest(0, "", "job-9"), std::invalid_argument);
  EXPECT_THROW(ToCancelRequest(1, "bad id", "job-9"), std::invalid_argument);
}

TEST(ValidateJobRequest, BadFieldsAndABadJobAreNamed) {
  msg::JobRequestMsg m = ValidSubmit();
  m.action("restart");
  EXPECT_REJECTED(ValidateJobRequestMsg(m, Limits{}, nullptr), "JobRequestMsg.action: 'restart'");
  m = ValidSubmit();
  m.request_id(0);
  EXPECT_REJECTED(ValidateJobRequestMsg(m, Limits{}, nullptr), "JobRequestMsg.request_id: 0");
  m = ValidSubmit();
  m.job_id("other");  // the job inside names another id
  EXPECT_REJECTED(ValidateJobRequestMsg(m, Limits{}, nullptr), "JobRequestMsg.job: JobSpec.job_id");
  m = ValidSubmit();
  m.job().cycle_speeds_mps()[1] = -1.0;
  EXPECT_REJECTED(ValidateJobRequestMsg(m, Limits{}, nullptr),
                  "JobRequestMsg.job: JobSpec.cycle_speeds_mps[1]");
  Limits few;
  few.max_steps = 2;
  EXPECT_REJECTED(ValidateJobRequestMsg(ValidSubmit(), few, nullptr), "JobRequestMsg.job: JobSpec.steps: 3");
  m = ValidSubmit();
  m.requester("x y");
  EXPECT_REJECTED(ValidateJobRequestMsg(m, Limits{}, nullptr), "JobRequestMsg.requester");
}

TEST(ValidateJobProgress, ServiceStatesAndAnyJob) {
  msg::JobProgressMsg p;
  p.job_id("job-9");
  p.steps_total(3);
  p.step(3);
  p.last_fit_rmse(kNaN);
  p.eta_s(kNaN);
  for (const char* state : {kJobQueued, kJobCancelled, kJobRefused, kJobDone}) {
    p.state(state);
    EXPECT_TRUE(ValidateJobProgressMsg(p, "", Limits{}).ok) << state;
  }
  p.steps_total(0);
  p.step(0);
  p.state(kJobRefused);  // a refused job may have no known steps
  EXPECT_TRUE(ValidateJobProgressMsg(p, "", Limits{}).ok);
  p.state(kJobQueued);
  EXPECT_REJECTED(ValidateJobProgressMsg(p, "", Limits{}), "JobProgressMsg.steps_total");
  p.job_id("bad id");
  EXPECT_REJECTED(ValidateJobProgressMsg(p, "", Limits{}), "JobProgressMsg.job_id");
}

TEST(DefaultJobId, CycleWindowAndModeInIdCharacters) {
  EXPECT_EQ(DefaultJobId("cycle_udds[190-250s]", "flexible"), "cycle_udds-190-250s-flexible");
  EXPECT_EQ(DefaultJobId("ngsim i-80 [v1] (0-60s)", "fixed"), "ngsim-i-80-v1-0-60s-fixed");
  EXPECT_EQ(DefaultJobId(std::string(100, 'a'), "fixed").size(), 64u);
  EXPECT_TRUE(IsValidId(DefaultJobId("[[x]]", "fixed")));
}

}  // namespace
}  // namespace powerflex::idl
