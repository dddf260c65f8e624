// idl::WireType (wire.h), the TopicDataType every participant registers: a payload Fast CDR
// cannot decode is refused (deserialize() false) instead of throwing out of the DataReader.
// The inputs are those of tests/fuzz/regressions/{model_cdr,worker_status_cdr,job_spec_cdr}/:
// a non-zero first encapsulation byte, an encapsulation kind other than (PL_)CDR_BE/LE (the
// XCDR2 0x0007), and a boolean octet other than 0 or 1. Before WireType, each of them threw
// eprosima::fastcdr::exception::BadParamException out of the generated deserialize() and a
// real worker aborted on the ModelMsg one.

#include <fastcdr/exceptions/Exception.h>
#include <fastdds/rtps/common/SerializedPayload.h>
#include <gtest/gtest.h>

#include <cstdint>
#include <cstring>
#include <vector>

#include "powerflex/idl/conversion.h"
#include "powerflex/idl/powerflex.h"
#include "powerflex/idl/powerflexPubSubTypes.h"
#include "powerflex/idl/wire.h"

namespace powerflex::idl {
namespace {

using eprosima::fastrtps::rtps::SerializedPayload_t;

template <typename P, typename Msg>
std::vector<std::uint8_t> Encode(const Msg& in) {
  P type;
  Msg copy = in;
  SerializedPayload_t payload(type.getSerializedSizeProvider(&copy)());
  EXPECT_TRUE(type.serialize(&copy, &payload));
  return std::vector<std::uint8_t>(payload.data, payload.data + payload.length);
}

SerializedPayload_t Payload(const std::vector<std::uint8_t>& bytes) {
  SerializedPayload_t payload(static_cast<std::uint32_t>(bytes.size()));
  std::memcpy(payload.data, bytes.data(), bytes.size());
  payload.length = static_cast<std::uint32_t>(bytes.size());
  return payload;
}

msg::ModelMsg SmallModel(bool clamp) {
  AdpModelSet set(Mode::kFlexible, 3, clamp, 0.0);
  Mlp net(3, {4});
  net.InitializeNguyenWidrow(1);
  set.Set(1, net, FitSummary{});
  return ToModelMsg("job-1", set, 1, 1, std::string(64, 'a'));
}

msg::WorkerStatusMsg Status() {
  msg::WorkerStatusMsg s;
  s.worker_id("w1");
  s.threads(2);
  s.state(kWorkerIdle);
  return s;
}

TEST(WireType, DecodesWhatTheGeneratedTypeDecodes) {
  const msg::ModelMsg in = SmallModel(true);
  SerializedPayload_t payload = Payload(Encode<msg::ModelMsgPubSubType>(in));
  WireType<msg::ModelMsgPubSubType> wire;
  msg::ModelMsg out;
  ASSERT_TRUE(wire.deserialize(&payload, &out));
  EXPECT_EQ(out.params(), in.params());
  EXPECT_EQ(out.layer_sizes(), in.layer_sizes());
  EXPECT_TRUE(out.clamp_nonnegative());
  EXPECT_STREQ(wire.getName(), msg::ModelMsgPubSubType().getName());
}

TEST(WireType, RefusesABooleanOctetOtherThanZeroOrOne) {
  // The clamp_nonnegative octet is the one byte in which the two encodings differ.
  const std::vector<std::uint8_t> with = Encode<msg::ModelMsgPubSubType>(SmallModel(true));
  const std::vector<std::uint8_t> without = Encode<msg::ModelMsgPubSubType>(SmallModel(false));
  ASSERT_EQ(with.size(), without.size());
  std::vector<std::size_t> differ;
  for (std::size_t i = 0; i < with.size(); ++i) {
    if (with[i] != without[i]) differ.push_back(i);
  }
  ASSERT_EQ(differ.size(), 1u);
  ASSERT_EQ(with[differ[0]], 1);
  std::vector<std::uint8_t> bad = with;
  bad[differ[0]] = 2;

  msg::ModelMsg out;
  SerializedPayload_t p1 = Payload(bad);
  msg::ModelMsgPubSubType generated;
  // The reason for WireType: the generated type lets Fast CDR's exception through.
  EXPECT_THROW(generated.deserialize(&p1, &out), eprosima::fastcdr::exception::Exception);
  SerializedPayload_t p2 = Payload(bad);
  WireType<msg::ModelMsgPubSubType> wire;
  EXPECT_FALSE(wire.deserialize(&p2, &out));
}

TEST(WireType, RefusesANonZeroFirstEncapsulationByte) {
  std::vector<std::uint8_t> bytes = Encode<msg::WorkerStatusMsgPubSubType>(Status());
  ASSERT_EQ(bytes[0], 0);
  bytes[0] = 1;
  msg::WorkerStatusMsg out;
  SerializedPayload_t p1 = Payload(bytes);
  EXPECT_THROW(msg::WorkerStatusMsgPubSubType().deserialize(&p1, &out),
               eprosima::fastcdr::exception::Exception);
  SerializedPayload_t p2 = Payload(bytes);
  EXPECT_FALSE(WireType<msg::WorkerStatusMsgPubSubType>().deserialize(&p2, &out));
}

TEST(WireType, RefusesAnUnknownEncapsulationKindOnEveryType) {
  // 0x0007 is XCDR2 little-endian (another DDS implementation's default); 0x0004 is CDR with
  // an undefined bit. Every type, keyed or not, must refuse both.
  auto check = [](auto wire, const std::vector<std::uint8_t>& good, const char* type) {
    for (std::uint8_t kind : {std::uint8_t{0x07}, std::uint8_t{0x04}}) {
      std::vector<std::uint8_t> bytes = good;
      bytes[1] = kind;
      SerializedPayload_t payload = Payload(bytes);
      void* data = wire.createData();
      bool decoded = true;
      EXPECT_NO_THROW(decoded = wire.deserialize(&payload, data)) << type;
      EXPECT_FALSE(decoded) << type << " with encapsulation kind " << int(kind);
      wire.deleteData(data);
    }
  };
  msg::JobSpec job;
  job.job_id("job-1");
  check(WireType<msg::JobSpecPubSubType>(), Encode<msg::JobSpecPubSubType>(job), "JobSpec");
  msg::ReachLayerMsg reach;
  reach.soc_lo({0.5f});
  check(WireType<msg::ReachLayerMsgPubSubType>(), Encode<msg::ReachLayerMsgPubSubType>(reach),
        "ReachLayerMsg");
  const msg::TaskMsg task = ToTaskMsg("job-1", 1, 1, 0, "w1", 0, Eigen::Matrix3Xd::Ones(3, 2));
  check(WireType<msg::TaskMsgPubSubType>(), Encode<msg::TaskMsgPubSubType>(task), "TaskMsg");
  msg::ResultMsg result;
  result.targets({1.0});
  check(WireType<msg::ResultMsgPubSubType>(), Encode<msg::ResultMsgPubSubType>(result),
        "ResultMsg");
  check(WireType<msg::ModelMsgPubSubType>(), Encode<msg::ModelMsgPubSubType>(SmallModel(true)),
        "ModelMsg");
  check(WireType<msg::WorkerStatusMsgPubSubType>(),
        Encode<msg::WorkerStatusMsgPubSubType>(Status()), "WorkerStatusMsg");
  msg::JobProgressMsg progress;
  progress.job_id("job-1");
  check(WireType<msg::JobProgressMsgPubSubType>(),
        Encode<msg::JobProgressMsgPubSubType>(progress), "JobProgressMsg");
  msg::JobRequestMsg request;
  request.job_id("job-1");
  check(WireType<msg::JobRequestMsgPubSubType>(), Encode<msg::JobRequestMsgPubSubType>(request),
        "JobRequestMsg");
}

TEST(WireType, ARefusedPayloadLeavesNothingAllocatedInTheSample) {
  // A TaskMsg whose states sequence declares as many doubles as there are bytes after its
  // length: Fast CDR's check (length <= bytes left) passes, it resizes states to 8 times the
  // payload and then refuses. WireType must not leave that allocation in the sample.
  msg::TaskMsg header;
  header.job_id("job-1");
  header.worker_id("w1");
  header.count(3);
  msg::TaskMsg one = header;
  one.states({1.0});
  const std::vector<std::uint8_t> a = Encode<msg::TaskMsgPubSubType>(header);
  const std::vector<std::uint8_t> b = Encode<msg::TaskMsgPubSubType>(one);
  std::size_t at = 0;  // the states length: the first byte in which the two differ
  while (at < a.size() && a[at] == b[at]) ++at;
  ASSERT_LT(at + 4, a.size());
  const std::uint32_t declared = 1u << 20;  // 1 MiB of payload after it, 8 MiB if believed
  std::vector<std::uint8_t> bytes(a.begin(), a.begin() + static_cast<std::ptrdiff_t>(at));
  bytes.resize(at + 4 + declared, 0);
  std::memcpy(bytes.data() + at, &declared, 4);  // little-endian host, CDR_LE payload
  ASSERT_EQ(a[1], 0x01) << "expected a little-endian encapsulation";

  msg::TaskMsg generated_out;
  SerializedPayload_t p1 = Payload(bytes);
  EXPECT_FALSE(msg::TaskMsgPubSubType().deserialize(&p1, &generated_out));
  EXPECT_GE(generated_out.states().capacity(), declared);  // what the generated type keeps

  msg::TaskMsg out = ToTaskMsg("job-2", 1, 1, 0, "w2", 0, Eigen::Matrix3Xd::Ones(3, 4));
  SerializedPayload_t p2 = Payload(bytes);
  EXPECT_FALSE(WireType<msg::TaskMsgPubSubType>().deserialize(&p2, &out));
  EXPECT_EQ(out.states().capacity(), 0u);
  EXPECT_EQ(out, msg::TaskMsg());
}

}  // namespace
}  // namespace powerflex::idl
