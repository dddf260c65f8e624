// deploy/qos/powerflex_profiles.xml loads in Fast DDS 2.9, every profile named in
// conversion.h exists with the QoS the design asks for, and entities can be created from
// each endpoint profile (inconsistent resource limits make creation fail).

#include <fastdds/rtps/transport/UDPv4TransportDescriptor.h>
#include <fastdds/rtps/transport/shared_mem/SharedMemTransportDescriptor.h>
#include <fastrtps/xmlparser/XMLProfileManager.h>
#include <gtest/gtest.h>
#include <unistd.h>

#include <algorithm>
#include <chrono>
#include <fastdds/dds/domain/DomainParticipant.hpp>
#include <fastdds/dds/domain/DomainParticipantFactory.hpp>
#include <fastdds/dds/publisher/DataWriter.hpp>
#include <fastdds/dds/publisher/Publisher.hpp>
#include <fastdds/dds/subscriber/DataReader.hpp>
#include <fastdds/dds/subscriber/SampleInfo.hpp>
#include <fastdds/dds/subscriber/Subscriber.hpp>
#include <fastdds/dds/topic/ContentFilteredTopic.hpp>
#include <fastdds/dds/topic/Topic.hpp>
#include <fastdds/dds/topic/TypeSupport.hpp>
#include <functional>
#include <map>
#include <memory>
#include <string>
#include <thread>
#include <vector>

#include "powerflex/idl/conversion.h"
#include "powerflex/idl/powerflexPubSubTypes.h"

namespace powerflex::idl {
namespace {

namespace dds = eprosima::fastdds::dds;
using eprosima::fastdds::rtps::SharedMemTransportDescriptor;
using eprosima::fastdds::rtps::UDPv4TransportDescriptor;

const std::string kProfilesFile =
    std::string(POWERFLEX_SOURCE_DIR) + "/deploy/qos/powerflex_profiles.xml";

class QosProfiles : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    ASSERT_EQ(dds::DomainParticipantFactory::get_instance()->load_XML_profiles_file(kProfilesFile),
              ReturnCode_t::RETCODE_OK)
        << kProfilesFile;
  }
};

TEST_F(QosProfiles, ParticipantsHaveThe20sLeaseAndTunedTransports) {
  for (const char* name : {kParticipantProfile, kParticipantProfileLan}) {
    SCOPED_TRACE(name);
    dds::DomainParticipantQos qos;
    ASSERT_EQ(
        dds::DomainParticipantFactory::get_instance()->get_participant_qos_from_profile(name, qos),
        ReturnCode_t::RETCODE_OK);
    const auto& disc = qos.wire_protocol().builtin.discovery_config;
    EXPECT_EQ(disc.leaseDuration, eprosima::fastrtps::Duration_t(20, 0));
    EXPECT_EQ(disc.leaseDuration_announcementperiod, eprosima::fastrtps::Duration_t(1, 0));
    EXPECT_FALSE(qos.transport().use_builtin_transports);
    // UDP only (no shared memory: its ports do not survive a SIGKILL and restart in Fast DDS
    // 2.9.1; powerflex_profiles.xml).
    ASSERT_EQ(qos.transport().user_transports.size(), 1u);
    int shm = 0;
    int udp = 0;
    for (const auto& t : qos.transport().user_transports) {
      if (auto s = std::dynamic_pointer_cast<SharedMemTransportDescriptor>(t)) {
        ++shm;
        EXPECT_EQ(s->segment_size(), 16u * 1024u * 1024u);
      } else if (auto u = std::dynamic_pointer_cast<UDPv4TransportDescriptor>(t)) {
        ++udp;
        EXPECT_EQ(u->receiveBufferSize, 4u * 1024u * 1024u);
        if (std::string(name) == kParticipantProfile) {
          ASSERT_EQ(u->interfaceWhiteList.size(), 1u);
          EXPECT_EQ(u->interfaceWhiteList[0], "127.0.0.1");
        } else {
          EXPECT_TRUE(u->interfaceWhiteList.empty());
        }
      }
    }
    EXPECT_EQ(shm, 0);
    EXPECT_EQ(udp, 1);
  }
  dds::DomainParticipantQos missing;
  EXPECT_NE(dds::DomainParticipantFactory::get_instance()->get_participant_qos_from_profile(
                "nope", missing),
            ReturnCode_t::RETCODE_OK);
}

// Two participants of one process exchange samples over the transport, as two processes do:
// with Fast DDS's default (INTRAPROCESS_FULL), a sample a reader refused, its history full, is
// never offered again by a writer of its own process (docs/fastdds.md;
// Node.AReaderThatRefusedABurstGetsAllOfItAndWhatFollows). Loading the file sets it.
TEST_F(QosProfiles, IntraprocessDeliveryIsOff) {
  EXPECT_EQ(eprosima::fastrtps::xmlparser::XMLProfileManager::library_settings()
                .intraprocess_delivery,
            eprosima::fastrtps::INTRAPROCESS_OFF);
}

// The design of deploy/qos/powerflex_profiles.xml (its header says why).
struct Expected {
  dds::DurabilityQosPolicyKind durability;
  bool keyed;
  // Keyed: at least this many keys (or unlimited). Unkeyed: the TRANSIENT_LOCAL writers keep
  // exactly this many samples (KEEP_LAST), the VOLATILE ones at most this many unacknowledged.
  std::int32_t writer_samples;
  std::int32_t reader_samples;  // unkeyed: the KEEP_ALL reader holds at most this many
};

bool AtLeast(std::int32_t value, std::int32_t wanted) { return value <= 0 || value >= wanted; }

TEST_F(QosProfiles, EndpointProfilesMatchTheDesignAndCreateEntities) {
  // Domain and topic prefix from the process id: safe under ctest -j.
  const int pid = static_cast<int>(::getpid());
  const dds::DomainId_t domain = static_cast<dds::DomainId_t>(100 + pid % 100);
  const std::string prefix = "pf/qos-test-" + std::to_string(pid);

  RegisterTypeObjects();
  auto* factory = dds::DomainParticipantFactory::get_instance();
  dds::DomainParticipant* participant =
      factory->create_participant_with_profile(domain, kParticipantProfile);
  ASSERT_NE(participant, nullptr) << "create_participant_with_profile(" << kParticipantProfile
                                  << ")";
  dds::Publisher* publisher = participant->create_publisher(dds::PUBLISHER_QOS_DEFAULT);
  dds::Subscriber* subscriber = participant->create_subscriber(dds::SUBSCRIBER_QOS_DEFAULT);
  ASSERT_NE(publisher, nullptr);
  ASSERT_NE(subscriber, nullptr);

  const std::map<std::string, dds::TypeSupport> types{
      {kJobTopic.name, dds::TypeSupport(new msg::JobSpecPubSubType())},
      {kReachTopic.name, dds::TypeSupport(new msg::ReachLayerMsgPubSubType())},
      {kTaskTopic.name, dds::TypeSupport(new msg::TaskMsgPubSubType())},
      {kResultTopic.name, dds::TypeSupport(new msg::ResultMsgPubSubType())},
      {kModelTopic.name, dds::TypeSupport(new msg::ModelMsgPubSubType())},
      {kWorkerStatusTopic.name, dds::TypeSupport(new msg::WorkerStatusMsgPubSubType())},
      {kJobProgressTopic.name, dds::TypeSupport(new msg::JobProgressMsgPubSubType())},
      {kJobRequestTopic.name, dds::TypeSupport(new msg::JobRequestMsgPubSubType())},
  };
  const auto kTransient = dds::TRANSIENT_LOCAL_DURABILITY_QOS;
  const auto kVolatile = dds::VOLATILE_DURABILITY_QOS;
  const std::map<std::string, Expected> expected{
      {kJobTopic.name, {kTransient, false, 1000, 256}},
      {kReachTopic.name, {kTransient, false, 100000, 256}},
      {kModelTopic.name, {kTransient, false, 100000, 256}},
      {kTaskTopic.name, {kVolatile, false, 5000, 256}},
      {kResultTopic.name, {kVolatile, false, 5000, 256}},
      {kWorkerStatusTopic.name, {kTransient, true, 1000, 0}},
      {kJobProgressTopic.name, {kTransient, true, 100, 0}},
      {kJobRequestTopic.name, {kTransient, false, 1000, 256}},
  };
  ASSERT_EQ(std::size(kAllTopics), expected.size());

  for (const TopicSpec& spec : kAllTopics) {
    SCOPED_TRACE(spec.name);
    const Expected& want = expected.at(spec.name);
    dds::TypeSupport type = types.at(spec.name);
    ASSERT_EQ(type.register_type(participant), ReturnCode_t::RETCODE_OK);
    dds::Topic* topic = participant->create_topic(TopicName(prefix, spec.name),
                                                  type.get_type_name(), dds::TOPIC_QOS_DEFAULT);
    ASSERT_NE(topic, nullptr);

    dds::DataWriterQos wq;
    ASSERT_EQ(publisher->get_datawriter_qos_from_profile(spec.writer_profile, wq),
              ReturnCode_t::RETCODE_OK)
        << spec.writer_profile;
    dds::DataReaderQos rq;
    ASSERT_EQ(subscriber->get_datareader_qos_from_profile(spec.reader_profile, rq),
              ReturnCode_t::RETCODE_OK)
        << spec.reader_profile;

    EXPECT_EQ(wq.reliability().kind, dds::RELIABLE_RELIABILITY_QOS);
    EXPECT_EQ(rq.reliability().kind, dds::RELIABLE_RELIABILITY_QOS);
    EXPECT_EQ(wq.durability().kind, want.durability);
    EXPECT_EQ(rq.durability().kind, want.durability);
    // Every type is bounded (idl/powerflex.idl), and only the two small status types have a key
    // (docs/fastdds.md: a keyed reader of Fast DDS 2.9.1 aborts on a GAP over a partly
    // received fragmented sample; these cannot be fragmented).
    EXPECT_TRUE(type->is_bounded());
    EXPECT_EQ(type->m_isGetKeyDefined, want.keyed);
    if (want.keyed) {
      EXPECT_LT(type->m_typeSize, 1024u) << "a keyed type must stay far below one datagram";
      EXPECT_EQ(wq.history().kind, dds::KEEP_LAST_HISTORY_QOS);
      EXPECT_EQ(rq.history().kind, dds::KEEP_LAST_HISTORY_QOS);
      EXPECT_EQ(wq.history().depth, 1);
      // A job's progress: 8 per key at the reader, so that a peer's sample on the key cannot
      // replace the service's before it is taken (every writer shares an instance's history).
      EXPECT_EQ(rq.history().depth, spec.name == std::string(kJobProgressTopic.name) ? 8 : 1);
      for (const dds::ResourceLimitsQosPolicy& rl : {wq.resource_limits(), rq.resource_limits()}) {
        EXPECT_TRUE(AtLeast(rl.max_instances, want.writer_samples)) << rl.max_instances;
        // max_samples must hold every instance's samples (or entity creation fails).
        EXPECT_GE(static_cast<std::int64_t>(rl.max_samples),
                  static_cast<std::int64_t>(rl.max_instances) * rl.max_samples_per_instance);
      }
    } else {
      // Writers: a history of the last writer_samples samples, each allocated at its own size.
      // KEEP_LAST for the volatile task and result topics too: a full KEEP_ALL writer waits
      // for every reliable reader, so one that never takes (any peer's) blocked it.
      EXPECT_EQ(wq.history().kind, dds::KEEP_LAST_HISTORY_QOS);
      EXPECT_EQ(wq.history().depth, want.writer_samples);
      EXPECT_EQ(wq.resource_limits().max_samples, want.writer_samples);
      EXPECT_EQ(wq.endpoint().history_memory_policy,
                eprosima::fastrtps::rtps::DYNAMIC_RESERVE_MEMORY_MODE);
      // Readers: KEEP_ALL up to reader_samples not yet taken, each in a slot of the type's
      // maximum (PREALLOCATED: a larger sample is refused before a byte of it is stored).
      EXPECT_EQ(rq.history().kind, dds::KEEP_ALL_HISTORY_QOS);
      EXPECT_EQ(rq.resource_limits().max_samples, want.reader_samples);
      EXPECT_EQ(rq.resource_limits().max_samples_per_instance, want.reader_samples);
      EXPECT_EQ(rq.endpoint().history_memory_policy, eprosima::fastrtps::rtps::PREALLOCATED_MEMORY_MODE);
      EXPECT_EQ(rq.resource_limits().allocated_samples, 1);
    }
    EXPECT_EQ(wq.data_sharing().kind(), dds::OFF);

    // The profile is usable: entity creation checks the QoS for consistency.
    dds::DataWriter* writer = publisher->create_datawriter_with_profile(topic, spec.writer_profile);
    EXPECT_NE(writer, nullptr) << "create_datawriter_with_profile(" << spec.writer_profile << ")";
    dds::DataReader* reader =
        subscriber->create_datareader_with_profile(topic, spec.reader_profile);
    EXPECT_NE(reader, nullptr) << "create_datareader_with_profile(" << spec.reader_profile << ")";
  }

  // The content filter a worker uses on the task topic compiles against the TaskMsg type.
  dds::Topic* task_topic = dynamic_cast<dds::Topic*>(
      participant->lookup_topicdescription(TopicName(prefix, kTaskTopic.name)));
  ASSERT_NE(task_topic, nullptr);
  dds::ContentFilteredTopic* filtered = participant->create_contentfilteredtopic(
      TopicName(prefix, kTaskTopic.name) + "/worker-1", task_topic, kTaskFilterExpression,
      {TaskFilterParameter("worker-1")});
  EXPECT_NE(filtered, nullptr);

  EXPECT_EQ(participant->delete_contained_entities(), ReturnCode_t::RETCODE_OK);
  EXPECT_EQ(factory->delete_participant(participant), ReturnCode_t::RETCODE_OK);
}

// The worker's content filter delivers only its own tasks, and a late-joining reader of the
// model topic gets the last sample of more keys than Fast DDS's default max_instances (10).
TEST_F(QosProfiles, TaskFilterAndLateJoinerOnModels) {
  const int pid = static_cast<int>(::getpid());
  const dds::DomainId_t domain = static_cast<dds::DomainId_t>(200 + pid % 30);
  const std::string prefix = "pf/qos-live-" + std::to_string(pid);
  RegisterTypeObjects();
  auto* factory = dds::DomainParticipantFactory::get_instance();
  dds::DomainParticipant* p = factory->create_participant_with_profile(domain, kParticipantProfile);
  ASSERT_NE(p, nullptr);
  dds::Publisher* pub = p->create_publisher(dds::PUBLISHER_QOS_DEFAULT);
  dds::Subscriber* sub = p->create_subscriber(dds::SUBSCRIBER_QOS_DEFAULT);
  dds::TypeSupport task_type(new msg::TaskMsgPubSubType());
  dds::TypeSupport model_type(new msg::ModelMsgPubSubType());
  ASSERT_EQ(task_type.register_type(p), ReturnCode_t::RETCODE_OK);
  ASSERT_EQ(model_type.register_type(p), ReturnCode_t::RETCODE_OK);
  dds::Topic* task_topic = p->create_topic(TopicName(prefix, kTaskTopic.name),
                                           task_type.get_type_name(), dds::TOPIC_QOS_DEFAULT);
  dds::Topic* model_topic = p->create_topic(TopicName(prefix, kModelTopic.name),
                                            model_type.get_type_name(), dds::TOPIC_QOS_DEFAULT);
  ASSERT_NE(task_topic, nullptr);
  ASSERT_NE(model_topic, nullptr);
  dds::ContentFilteredTopic* mine =
      p->create_contentfilteredtopic(TopicName(prefix, kTaskTopic.name) + "/w1", task_topic,
                                     kTaskFilterExpression, {TaskFilterParameter("worker-1")});
  ASSERT_NE(mine, nullptr);
  dds::DataReader* task_reader =
      sub->create_datareader_with_profile(mine, kTaskTopic.reader_profile);
  dds::DataWriter* task_writer =
      pub->create_datawriter_with_profile(task_topic, kTaskTopic.writer_profile);
  dds::DataWriter* model_writer =
      pub->create_datawriter_with_profile(model_topic, kModelTopic.writer_profile);
  ASSERT_NE(task_reader, nullptr);
  ASSERT_NE(task_writer, nullptr);
  ASSERT_NE(model_writer, nullptr);

  auto wait_for = [](const std::function<bool()>& done) {
    const auto deadline = std::chrono::steady_clock::now() + std::chrono::seconds(10);
    while (!done() && std::chrono::steady_clock::now() < deadline) {
      std::this_thread::sleep_for(std::chrono::milliseconds(10));
    }
    return done();
  };
  dds::PublicationMatchedStatus matched;
  ASSERT_TRUE(wait_for([&] {
    task_writer->get_publication_matched_status(matched);
    return matched.current_count >= 1;
  }));

  // Tasks 0..5 alternate between worker-1 and worker-2.
  for (std::uint64_t id = 0; id < 6; ++id) {
    msg::TaskMsg t = ToTaskMsg("job-1", 0, id, 0, id % 2 == 0 ? "worker-1" : "worker-2",
                               static_cast<std::int64_t>(id), Eigen::Matrix3Xd::Zero(3, 1));
    ASSERT_TRUE(task_writer->write(&t));
  }
  std::vector<std::uint64_t> received;
  wait_for([&] {
    msg::TaskMsg t;
    dds::SampleInfo info;
    while (task_reader->take_next_sample(&t, &info) == ReturnCode_t::RETCODE_OK) {
      if (info.valid_data) received.push_back(t.task_id());
    }
    return received.size() >= 3;
  });
  std::this_thread::sleep_for(std::chrono::milliseconds(200));  // nothing else may arrive
  msg::TaskMsg extra;
  dds::SampleInfo info;
  while (task_reader->take_next_sample(&extra, &info) == ReturnCode_t::RETCODE_OK) {
    if (info.valid_data) received.push_back(extra.task_id());
  }
  EXPECT_EQ(received, (std::vector<std::uint64_t>{0, 2, 4}));

  // 20 steps, two versions of step 0 (the topic has no key): a reader created afterwards gets
  // all 21 samples of the writer's history, so version 2 for step 0.
  AdpModelSet set(Mode::kFixed, 20);
  for (int k = 0; k < 20; ++k) set.Set(k, Mlp(1, {2}), FitSummary{});
  for (int k = 0; k < 20; ++k) {
    msg::ModelMsg m = ToModelMsg("job-1", set, k, 1, "");
    ASSERT_TRUE(model_writer->write(&m)) << k;
  }
  msg::ModelMsg v2 = ToModelMsg("job-1", set, 0, 2, "");
  ASSERT_TRUE(model_writer->write(&v2));
  dds::DataReader* model_reader =
      sub->create_datareader_with_profile(model_topic, kModelTopic.reader_profile);
  ASSERT_NE(model_reader, nullptr);
  std::map<int, std::uint64_t> versions;  // the newest per step, as a receiver keeps it
  int samples = 0;
  EXPECT_TRUE(wait_for([&] {
    msg::ModelMsg m;
    dds::SampleInfo si;
    while (model_reader->take_next_sample(&m, &si) == ReturnCode_t::RETCODE_OK) {
      if (!si.valid_data) continue;
      ++samples;
      versions[m.step()] = std::max(versions[m.step()], m.version());
    }
    return samples >= 21;  // not versions.size() >= 20: step 0's version 2 can come last
  }));
  EXPECT_EQ(samples, 21);
  EXPECT_EQ(versions.size(), 20u);
  EXPECT_EQ(versions[0], 2u);
  EXPECT_EQ(versions[19], 1u);

  EXPECT_EQ(p->delete_contained_entities(), ReturnCode_t::RETCODE_OK);
  EXPECT_EQ(factory->delete_participant(p), ReturnCode_t::RETCODE_OK);
}

}  // namespace
}  // namespace powerflex::idl
