// The generated code works: messages go through the generated TopicDataTypes (CDR into a
// SerializedPayload_t and back) unchanged, keys distinguish instances as declared in the IDL,
// and malformed payloads (truncated, hostile declared lengths) are refused without crashing.

#include <fastdds/rtps/common/InstanceHandle.h>
#include <fastdds/rtps/common/SerializedPayload.h>
#include <gtest/gtest.h>

#include <cstring>
#include <functional>

#include "powerflex/idl/conversion.h"
#include "powerflex/idl/powerflex.h"
#include "powerflex/idl/powerflexPubSubTypes.h"

namespace powerflex::idl {
namespace {

using eprosima::fastrtps::rtps::InstanceHandle_t;
using eprosima::fastrtps::rtps::SerializedPayload_t;

template <typename PubSubType, typename Msg>
bool RoundTrip(const Msg& in, Msg* out, SerializedPayload_t* payload_out = nullptr) {
  PubSubType type;
  Msg copy = in;  // serialize() takes a non-const pointer
  SerializedPayload_t payload(type.getSerializedSizeProvider(&copy)());
  if (!type.serialize(&copy, &payload)) return false;
  if (payload_out) {
    payload_out->reserve(payload.length);
    std::memcpy(payload_out->data, payload.data, payload.length);
    payload_out->length = payload.length;
    payload_out->encapsulation = payload.encapsulation;
  }
  return type.deserialize(&payload, out);
}

msg::ModelMsg BigModel(int step, std::uint64_t version) {
  // 3 inputs, four 200-wide hidden layers: 800 + 3 * 40200 + 201 = 121,601 parameters (about 1 MB).
  AdpModelSet set(Mode::kFlexible, 50);
  Mlp net(3, {200, 200, 200, 200});
  net.InitializeNguyenWidrow(static_cast<std::uint64_t>(step));
  MlpNormalization norm;
  norm.input_offset = Eigen::Vector3d(0.0, 0.0, 0.6);
  norm.input_scale = Eigen::Vector3d(3.5, 2.5, 0.1);
  norm.output_offset = 10.0;
  norm.output_scale = 2.0;
  net.set_normalization(norm);
  FitSummary fit;
  fit.train_rmse = 0.25;
  fit.holdout_rmse = 0.5;  // no NaN: the generated operator== compares with ==
  fit.effective_params = 1000.0;
  fit.alpha = 0.125;
  fit.beta = 8.0;
  set.Set(step, net, fit);
  return ToModelMsg("job-1", set, step, version, std::string(64, 'f'));
}

TEST(Serialization, ModelMsgRoundTrip) {
  const msg::ModelMsg in = BigModel(7, 3);
  ASSERT_EQ(in.params().size(), 121601u);
  msg::ModelMsg out;
  ASSERT_TRUE((RoundTrip<msg::ModelMsgPubSubType>(in, &out)));
  EXPECT_TRUE(in == out);
  EXPECT_EQ(
      std::memcmp(in.params().data(), out.params().data(), in.params().size() * sizeof(double)), 0);
  const JobContext job{"job-1", 50, Mode::kFlexible, std::string(64, 'f')};
  EXPECT_TRUE(ValidateModelMsg(out, job, 3).ok) << ValidateModelMsg(out, job, 3).reason;
}

TEST(Serialization, NaNSurvivesTheWire) {
  AdpModelSet set(Mode::kFixed, 2);
  set.Set(1, Mlp(1, {2}), FitSummary{});  // FitSummary defaults are NaN
  const msg::ModelMsg in = ToModelMsg("j", set, 1, 1, "");
  msg::ModelMsg out;
  ASSERT_TRUE((RoundTrip<msg::ModelMsgPubSubType>(in, &out)));
  EXPECT_TRUE(std::isnan(out.fit_holdout_rmse()));
  EXPECT_TRUE(std::isnan(out.fit_train_rmse()));
}

TEST(Serialization, TaskMsgRoundTrip) {
  Eigen::Matrix3Xd states(3, 1000);
  for (Eigen::Index i = 0; i < states.cols(); ++i) {
    states.col(i) << 0.001 * static_cast<double>(i), -1.0 / static_cast<double>(i + 1),
        0.5 + 1e-4 * static_cast<double>(i);
  }
  const msg::TaskMsg in = ToTaskMsg("job-1", 12, 0xFFFFFFFFFFFFULL, 4, "worker-9", 9000, states);
  msg::TaskMsg out;
  ASSERT_TRUE((RoundTrip<msg::TaskMsgPubSubType>(in, &out)));
  EXPECT_TRUE(in == out);
  EXPECT_EQ(FromTaskMsg(out), states);
}

TEST(Serialization, FitTaskAndFitResultRoundTrip) {
  Eigen::Matrix3Xd states(3, 300);
  Eigen::VectorXd targets(300);
  std::vector<TargetStatus> status(300, TargetStatus::kOk);
  for (Eigen::Index i = 0; i < states.cols(); ++i) {
    states.col(i) << 0.01 * static_cast<double>(i), -0.5, 0.55 + 1e-4 * static_cast<double>(i);
    targets(i) = 1.0 / static_cast<double>(i + 3);
  }
  status[7] = TargetStatus::kNonFinite;
  targets(7) = std::numeric_limits<double>::quiet_NaN();
  const msg::TaskMsg in = ToFitTaskMsg("job-1", 12, 77, 1, "worker-9", 3, states, targets, status);
  msg::TaskMsg out;
  ASSERT_TRUE((RoundTrip<msg::TaskMsgPubSubType>(in, &out)));
  const FitTask t = FromFitTaskMsg(out);
  EXPECT_EQ(t.member, 3);
  EXPECT_EQ(t.states, states);
  EXPECT_EQ(t.status, status);
  EXPECT_TRUE(std::isnan(t.targets(7)));
  EXPECT_EQ(t.targets.head(7), targets.head(7));
  EXPECT_EQ(t.targets.tail(292), targets.tail(292));

  FitSummary fit;
  fit.iterations = 9;
  fit.termination = FitSummary::Termination::kParamChange;
  fit.train_rmse = 1.0 / 3.0;
  fit.effective_params = 17.25;
  fit.alpha = 1e-3;
  fit.beta = 2e3;
  const Eigen::VectorXd params = Eigen::VectorXd::LinSpaced(105, -2.0, 2.0 / 3.0);
  const msg::ResultMsg rin = ToFitResultMsg(out, "worker-9", params, fit, 0.125);
  msg::ResultMsg rout;
  ASSERT_TRUE((RoundTrip<msg::ResultMsgPubSubType>(rin, &rout)));
  const FitResult r = FromFitResultMsg(rout);
  EXPECT_EQ(r.member, 3);
  EXPECT_EQ(r.params, params);
  EXPECT_EQ(r.fit.iterations, 9);
  EXPECT_EQ(r.fit.termination, FitSummary::Termination::kParamChange);
  EXPECT_EQ(r.fit.train_rmse, 1.0 / 3.0);
  EXPECT_TRUE(std::isnan(r.fit.holdout_rmse));
  EXPECT_EQ(r.compute_s, 0.125);
}

// Only the two small status types are keyed (docs/fastdds.md: a keyed reader of Fast DDS 2.9.1
// aborts on a GAP over a partly received fragmented sample), and their key is their id.
TEST(Serialization, OnlyTheSmallStatusTypesAreKeyed) {
  EXPECT_FALSE(msg::JobSpecPubSubType().m_isGetKeyDefined);
  EXPECT_FALSE(msg::ReachLayerMsgPubSubType().m_isGetKeyDefined);
  EXPECT_FALSE(msg::ModelMsgPubSubType().m_isGetKeyDefined);
  EXPECT_FALSE(msg::TaskMsgPubSubType().m_isGetKeyDefined);
  EXPECT_FALSE(msg::ResultMsgPubSubType().m_isGetKeyDefined);
  EXPECT_FALSE(msg::JobRequestMsgPubSubType().m_isGetKeyDefined);
  msg::JobProgressMsgPubSubType type;
  ASSERT_TRUE(type.m_isGetKeyDefined);
  ASSERT_TRUE(msg::WorkerStatusMsgPubSubType().m_isGetKeyDefined);
  auto key = [&type](msg::JobProgressMsg m) {
    InstanceHandle_t h;
    EXPECT_TRUE(type.getKey(&m, &h, false));
    return h;
  };
  msg::JobProgressMsg a;
  a.job_id("job-1");
  a.step(3);
  msg::JobProgressMsg later = a;
  later.step(2);
  later.state("training");
  msg::JobProgressMsg other_job = a;
  other_job.job_id("job-2");
  EXPECT_EQ(key(a), key(later));  // a newer report replaces the old one (KEEP_LAST 1 per key)
  EXPECT_NE(key(a), key(other_job));
}

// Every type is bounded, and its largest message is the one its bounds allow: each bulk
// sequence at its bound (the Limits defaults) serialises within the type's maximum, which is
// what a PREALLOCATED reader's slot holds.
TEST(Serialization, EveryTypeIsBoundedAndHoldsItsLargestMessage) {
  msg::JobSpec job;
  job.config_toml(std::vector<char>(msg::MAX_CONFIG_BYTES, '#'));
  job.cycle_speeds_mps(std::vector<double>(msg::MAX_CYCLE_SAMPLES, 1.0));
  for (auto* v : {&job.map_speed_rad_s(), &job.map_torque_Nm(), &job.map_fuel_g_s(),
                  &job.full_load_speed_rad_s(), &job.full_load_torque_Nm()}) {
    v->assign(msg::MAX_MAP_POINTS, 1.0);
  }
  job.job_id(std::string(64, 'j'));
  msg::JobSpecPubSubType job_type;
  EXPECT_TRUE(job_type.is_bounded());
  EXPECT_LE(job_type.getSerializedSizeProvider(&job)(), job_type.m_typeSize);
  msg::JobRequestMsg request;
  request.job(job);
  msg::JobRequestMsgPubSubType request_type;
  EXPECT_TRUE(request_type.is_bounded());
  EXPECT_LE(request_type.getSerializedSizeProvider(&request)(), request_type.m_typeSize);
  msg::ModelMsg model;
  model.params(std::vector<double>(msg::MAX_PARAMS, 1.0));
  msg::ModelMsgPubSubType model_type;
  EXPECT_TRUE(model_type.is_bounded());
  EXPECT_LE(model_type.getSerializedSizeProvider(&model)(), model_type.m_typeSize);
  // And the bound is what sets the maximum: the rest of a model is under 1 KB.
  EXPECT_LT(model_type.m_typeSize, (msg::MAX_PARAMS + 1) * 8 + 1024);
  msg::ReachLayerMsg reach;
  reach.soc_lo(std::vector<float>(msg::MAX_CELLS, 0.5f));
  reach.soc_hi(std::vector<float>(msg::MAX_CELLS, 0.6f));
  msg::ReachLayerMsgPubSubType reach_type;
  EXPECT_TRUE(reach_type.is_bounded());
  EXPECT_LE(reach_type.getSerializedSizeProvider(&reach)(), reach_type.m_typeSize);
  msg::TaskMsg task;
  task.states(std::vector<double>(msg::MAX_FIT_STATES, 0.5));
  task.targets(std::vector<double>(msg::MAX_SAMPLES_PER_STEP, 1.0));
  task.sample_status(std::vector<std::uint8_t>(msg::MAX_SAMPLES_PER_STEP, 0));
  msg::TaskMsgPubSubType task_type;
  EXPECT_TRUE(task_type.is_bounded());
  EXPECT_LE(task_type.getSerializedSizeProvider(&task)(), task_type.m_typeSize);
  msg::ResultMsg result;
  for (auto* v : {&result.targets(), &result.argmin_w_e(), &result.argmin_dT()}) {
    v->assign(msg::MAX_STATES_PER_TASK, 1.0);
  }
  result.sample_status(std::vector<std::uint8_t>(msg::MAX_STATES_PER_TASK, 0));
  result.params(std::vector<double>(msg::MAX_PARAMS, 1.0));
  msg::ResultMsgPubSubType result_type;
  EXPECT_TRUE(result_type.is_bounded());
  EXPECT_LE(result_type.getSerializedSizeProvider(&result)(), result_type.m_typeSize);
  EXPECT_TRUE(msg::WorkerStatusMsgPubSubType().is_bounded());
  EXPECT_TRUE(msg::JobProgressMsgPubSubType().is_bounded());
}

TEST(Serialization, TruncatedPayloadIsRefused) {
  const msg::TaskMsg in = ToTaskMsg("job-1", 1, 1, 0, "w", 0, Eigen::Matrix3Xd::Ones(3, 10));
  SerializedPayload_t payload;
  msg::TaskMsg out;
  ASSERT_TRUE((RoundTrip<msg::TaskMsgPubSubType>(in, &out, &payload)));
  payload.length /= 2;
  msg::TaskMsgPubSubType type;
  EXPECT_FALSE(type.deserialize(&payload, &out));
}

TEST(Serialization, HostileDeclaredSequenceLengthIsRefused) {
  // With an empty states sequence its 4-byte length is the last thing in the payload.
  msg::TaskMsg in;
  in.job_id("job-1");
  in.worker_id("w");
  in.count(3);
  SerializedPayload_t payload;
  msg::TaskMsg out;
  ASSERT_TRUE((RoundTrip<msg::TaskMsgPubSubType>(in, &out, &payload)));
  ASSERT_GE(payload.length, 8u);
  std::uint32_t zero = 0;
  ASSERT_EQ(std::memcmp(payload.data + payload.length - 4, &zero, 4), 0);
  const std::uint32_t hostile = 0x7FFFFFFFu;  // 2^31 - 1 doubles = 16 GiB if believed
  std::memcpy(payload.data + payload.length - 4, &hostile, 4);  // little-endian host
  msg::TaskMsgPubSubType type;
  EXPECT_FALSE(type.deserialize(&payload, &out));
}

}  // namespace
}  // namespace powerflex::idl
