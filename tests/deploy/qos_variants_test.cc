// A deployment profiles file (deploy/qos/powerflex_<variant>.xml, made by make_profiles.py)
// loads in Fast DDS 2.9, its powerflex_participant is the variant it claims to be, a
// participant and every endpoint of the service can be created from it, and two participants
// made from it discover each other and deliver a sample.
//
// Fast DDS keeps loaded profiles for the life of the process and refuses a second file with the
// same profile names, so one process checks one file: tests/CMakeLists.txt runs this binary once
// per file with
//   POWERFLEX_TEST_QOS_FILE   the profiles file
//   POWERFLEX_TEST_QOS_KIND   one_machine | lan | discovery_client
//   POWERFLEX_TEST_DS_PORT    (discovery_client) the server port the file must name
//   POWERFLEX_TEST_DS_LIVE    1: a discovery server is running there, so exchange data (set by
//                             tests/deploy/qos_discovery_test.sh, which starts one); otherwise
//                             a client only has to be creatable.

#include <fastdds/rtps/transport/UDPv4TransportDescriptor.h>
#include <fastdds/rtps/transport/shared_mem/SharedMemTransportDescriptor.h>
#include <gtest/gtest.h>
#include <unistd.h>

#include <chrono>
#include <cstdlib>
#include <fastdds/dds/domain/DomainParticipant.hpp>
#include <fastdds/dds/domain/DomainParticipantFactory.hpp>
#include <fastdds/dds/publisher/DataWriter.hpp>
#include <fastdds/dds/publisher/Publisher.hpp>
#include <fastdds/dds/subscriber/DataReader.hpp>
#include <fastdds/dds/subscriber/SampleInfo.hpp>
#include <fastdds/dds/subscriber/Subscriber.hpp>
#include <fastdds/dds/topic/Topic.hpp>
#include <fastdds/dds/topic/TypeSupport.hpp>
#include <functional>
#include <map>
#include <memory>
#include <sstream>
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
using eprosima::fastrtps::rtps::DiscoveryProtocol_t;

std::string Env(const char* name) {
  const char* v = std::getenv(name);
  return v == nullptr ? std::string() : std::string(v);
}

class QosVariant : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    file_ = Env("POWERFLEX_TEST_QOS_FILE");
    kind_ = Env("POWERFLEX_TEST_QOS_KIND");
    ASSERT_FALSE(file_.empty()) << "set POWERFLEX_TEST_QOS_FILE (see tests/CMakeLists.txt)";
    ASSERT_TRUE(kind_ == "one_machine" || kind_ == "lan" || kind_ == "discovery_client")
        << "POWERFLEX_TEST_QOS_KIND='" << kind_ << "'";
    ASSERT_EQ(dds::DomainParticipantFactory::get_instance()->load_XML_profiles_file(file_),
              ReturnCode_t::RETCODE_OK)
        << file_;
  }
  void SetUp() override {
    if (file_.empty() || kind_.empty()) GTEST_FAIL() << "suite set-up failed";
  }
  static std::string file_;
  static std::string kind_;
};
std::string QosVariant::file_;
std::string QosVariant::kind_;

TEST_F(QosVariant, ParticipantProfileIsTheClaimedVariant) {
  SCOPED_TRACE(file_);
  dds::DomainParticipantQos qos;
  ASSERT_EQ(dds::DomainParticipantFactory::get_instance()->get_participant_qos_from_profile(
                kParticipantProfile, qos),
            ReturnCode_t::RETCODE_OK);
  // The variants keep the source's failure-detection timing.
  const auto& disc = qos.wire_protocol().builtin.discovery_config;
  EXPECT_EQ(disc.leaseDuration, eprosima::fastrtps::Duration_t(20, 0));
  EXPECT_EQ(disc.leaseDuration_announcementperiod, eprosima::fastrtps::Duration_t(1, 0));
  EXPECT_FALSE(qos.transport().use_builtin_transports);

  int shm = 0;
  std::vector<std::shared_ptr<UDPv4TransportDescriptor>> udp;
  for (const auto& t : qos.transport().user_transports) {
    if (auto s = std::dynamic_pointer_cast<SharedMemTransportDescriptor>(t)) {
      ++shm;
      EXPECT_EQ(s->segment_size(), 16u * 1024u * 1024u);
    } else if (auto u = std::dynamic_pointer_cast<UDPv4TransportDescriptor>(t)) {
      udp.push_back(u);
    } else {
      ADD_FAILURE() << "unexpected transport descriptor";
    }
  }
  ASSERT_EQ(udp.size(), 1u);
  EXPECT_EQ(udp[0]->receiveBufferSize, 4u * 1024u * 1024u);
  EXPECT_EQ(udp[0]->sendBufferSize, 4u * 1024u * 1024u);

  // No variant uses shared memory (powerflex_profiles.xml says why).
  EXPECT_EQ(shm, 0);
  if (kind_ == "one_machine") {
    ASSERT_EQ(udp[0]->interfaceWhiteList.size(), 1u);
    EXPECT_EQ(udp[0]->interfaceWhiteList[0], "127.0.0.1");
    EXPECT_EQ(disc.discoveryProtocol, DiscoveryProtocol_t::SIMPLE);
  } else if (kind_ == "lan") {
    EXPECT_TRUE(udp[0]->interfaceWhiteList.empty());
    EXPECT_EQ(disc.discoveryProtocol, DiscoveryProtocol_t::SIMPLE);
  } else {
    EXPECT_TRUE(udp[0]->interfaceWhiteList.empty());
    EXPECT_EQ(disc.discoveryProtocol, DiscoveryProtocol_t::CLIENT);
    ASSERT_EQ(disc.m_DiscoveryServers.size(), 1u);
    const auto& server = disc.m_DiscoveryServers.front();
    // fast-discovery-server -i 0 announces this GUID prefix ("DS" 00 "_EPROSIMA").
    std::ostringstream prefix;
    prefix << server.guidPrefix;
    EXPECT_EQ(prefix.str(), "44.53.00.5f.45.50.52.4f.53.49.4d.41");
    ASSERT_EQ(server.metatrafficUnicastLocatorList.size(), 1u);
    const auto& loc = *server.metatrafficUnicastLocatorList.begin();
    EXPECT_EQ(loc.kind, LOCATOR_KIND_UDPv4);
    const std::string port = Env("POWERFLEX_TEST_DS_PORT");
    EXPECT_EQ(loc.port, static_cast<std::uint32_t>(std::stoul(port.empty() ? "11811" : port)));
  }
}

bool WaitFor(const std::function<bool()>& done) {
  // Waiting for an event, not asserting a duration: discovery takes about 1 s here.
  const auto deadline = std::chrono::steady_clock::now() + std::chrono::seconds(20);
  while (!done() && std::chrono::steady_clock::now() < deadline) {
    std::this_thread::sleep_for(std::chrono::milliseconds(20));
  }
  return done();
}

struct Endpoints {
  dds::DomainParticipant* participant = nullptr;
  dds::Publisher* publisher = nullptr;
  dds::Subscriber* subscriber = nullptr;
  std::map<std::string, dds::DataWriter*> writers;
  std::map<std::string, dds::DataReader*> readers;
};

// A participant from the file's powerflex_participant with one writer and one reader per topic.
void MakeEndpoints(dds::DomainId_t domain, const std::string& prefix, Endpoints* e) {
  auto* factory = dds::DomainParticipantFactory::get_instance();
  e->participant = factory->create_participant_with_profile(domain, kParticipantProfile);
  ASSERT_NE(e->participant, nullptr)
      << "create_participant_with_profile(" << kParticipantProfile << ")";
  e->publisher = e->participant->create_publisher(dds::PUBLISHER_QOS_DEFAULT);
  e->subscriber = e->participant->create_subscriber(dds::SUBSCRIBER_QOS_DEFAULT);
  ASSERT_NE(e->publisher, nullptr);
  ASSERT_NE(e->subscriber, nullptr);
  const std::map<std::string, std::function<dds::TopicDataType*()>> types{
      {kJobTopic.name, [] { return new msg::JobSpecPubSubType(); }},
      {kReachTopic.name, [] { return new msg::ReachLayerMsgPubSubType(); }},
      {kTaskTopic.name, [] { return new msg::TaskMsgPubSubType(); }},
      {kResultTopic.name, [] { return new msg::ResultMsgPubSubType(); }},
      {kModelTopic.name, [] { return new msg::ModelMsgPubSubType(); }},
      {kWorkerStatusTopic.name, [] { return new msg::WorkerStatusMsgPubSubType(); }},
      {kJobProgressTopic.name, [] { return new msg::JobProgressMsgPubSubType(); }},
      {kJobRequestTopic.name, [] { return new msg::JobRequestMsgPubSubType(); }},
  };
  for (const TopicSpec& spec : kAllTopics) {
    SCOPED_TRACE(spec.name);
    dds::TypeSupport type(types.at(spec.name)());
    ASSERT_EQ(type.register_type(e->participant), ReturnCode_t::RETCODE_OK);
    dds::Topic* topic = e->participant->create_topic(TopicName(prefix, spec.name),
                                                     type.get_type_name(), dds::TOPIC_QOS_DEFAULT);
    ASSERT_NE(topic, nullptr);
    e->writers[spec.name] =
        e->publisher->create_datawriter_with_profile(topic, spec.writer_profile);
    e->readers[spec.name] =
        e->subscriber->create_datareader_with_profile(topic, spec.reader_profile);
    EXPECT_NE(e->writers[spec.name], nullptr) << spec.writer_profile;
    EXPECT_NE(e->readers[spec.name], nullptr) << spec.reader_profile;
  }
}

void Delete(Endpoints* e) {
  if (e->participant == nullptr) return;
  EXPECT_EQ(e->participant->delete_contained_entities(), ReturnCode_t::RETCODE_OK);
  EXPECT_EQ(dds::DomainParticipantFactory::get_instance()->delete_participant(e->participant),
            ReturnCode_t::RETCODE_OK);
  e->participant = nullptr;
}

TEST_F(QosVariant, TwoParticipantsFromTheFileExchangeTasks) {
  SCOPED_TRACE(file_);
  // Domain and prefix from the process id: safe under ctest -j and beside other jobs.
  const int pid = static_cast<int>(::getpid());
  const dds::DomainId_t domain = static_cast<dds::DomainId_t>(120 + pid % 100);
  const std::string prefix = "pf/qos-variant-" + std::to_string(pid);
  RegisterTypeObjects();
  Endpoints a;
  Endpoints b;
  MakeEndpoints(domain, prefix, &a);
  MakeEndpoints(domain, prefix, &b);
  const bool exchange = kind_ != "discovery_client" || Env("POWERFLEX_TEST_DS_LIVE") == "1";
  if (exchange && !HasFatalFailure()) {
    // A writes tasks, B reads them: the participants found each other through the variant's
    // discovery (multicast or the discovery server) and its transports carried the data.
    dds::DataWriter* writer = a.writers.at(kTaskTopic.name);
    dds::DataReader* reader = b.readers.at(kTaskTopic.name);
    ASSERT_TRUE(WaitFor([&] {
      dds::PublicationMatchedStatus s;
      writer->get_publication_matched_status(s);
      return s.current_count >= 2;  // its own participant's reader and B's
    })) << "the two participants did not discover each other";
    for (std::uint64_t id = 0; id < 3; ++id) {
      msg::TaskMsg t = ToTaskMsg("job-1", 0, id, 0, "worker-1", static_cast<std::int64_t>(id),
                                 Eigen::Matrix3Xd::Zero(3, 1));
      ASSERT_TRUE(writer->write(&t));
    }
    std::vector<std::uint64_t> got;
    WaitFor([&] {
      msg::TaskMsg t;
      dds::SampleInfo info;
      while (reader->take_next_sample(&t, &info) == ReturnCode_t::RETCODE_OK) {
        if (info.valid_data) got.push_back(t.task_id());
      }
      return got.size() >= 3;
    });
    EXPECT_EQ(got, (std::vector<std::uint64_t>{0, 1, 2}));
  }
  Delete(&b);
  Delete(&a);
}

}  // namespace
}  // namespace powerflex::idl
