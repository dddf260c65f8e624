// powerflex-capture-samples: records the serialized payloads that real powerflex processes put
// on the wire, as the seeds of the message fuzz targets (tests/fuzz/capture.sh,
// tests/fuzz/corpus/README.md).
//
// It joins a domain and prefix like any participant, registers under each real type name a
// TopicDataType (RawType) whose deserialize() keeps the bytes as they arrived (the
// SerializedPayload_t: 4-byte encapsulation header, then the CDR), subscribes to every topic
// of the catalogue with the project's reader profiles, and writes each sample to
// OUT/<target>/ok-<topic>-<n>.cdr: per topic the first --per-topic samples, then any sample of
// a size not kept yet (a fit task after targets tasks, a final progress report), up to
// --max-per-topic in all, each at most --max-bytes. A sample equal to a file already in the
// directory is not kept again (durable topics resend), and numbering goes on after the files
// there, so a second capture (--only TOPIC) adds to the first. It stops on SIGINT/SIGTERM or after --seconds and prints how many samples it saw,
// kept and skipped per topic.
//
// With --send TOPIC --file F it instead publishes the bytes of F, unchanged, as one sample of
// TOPIC (writer profile of the catalogue), waits --seconds, and exits: a hostile writer of
// raw payloads, to check a finding of the fuzzers against real processes.
//
//   powerflex-capture-samples --domain D --prefix P --out DIR [--per-topic N]
//                             [--max-per-topic M] [--max-bytes B] [--seconds S] [--only TOPIC]...
//   powerflex-capture-samples --domain D --prefix P --send TOPIC --file F [--seconds S]

#include <CLI/CLI.hpp>

#include <algorithm>
#include <chrono>
#include <cstdint>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <iterator>
#include <map>
#include <memory>
#include <set>
#include <string>
#include <thread>
#include <vector>

#include <fastdds/dds/topic/TopicDataType.hpp>

#include "powerflex/dds/node.h"
#include "powerflex/idl/conversion.h"
#include "powerflex/idl/powerflexPubSubTypes.h"
#include "powerflex/runtime/signals.h"

namespace {

using namespace powerflex;
namespace fs = std::filesystem;
using eprosima::fastrtps::rtps::InstanceHandle_t;
using eprosima::fastrtps::rtps::SerializedPayload_t;

/// One payload as it arrived (or is to be sent): encapsulation header and CDR.
struct RawSample {
  std::vector<std::uint8_t> bytes;
};

/// A TopicDataType that matches the generated type P (same name, same key kind, same maximum
/// size) but keeps the bytes instead of decoding them. The key of a sample, when Fast DDS asks
/// for it (the writer side of --send; a reader whose writer sent no key hash), is P's key of
/// the decoded bytes, or all zeros when they do not decode. (Node registers it as
// idl::WireType<RawType<P>>, whose deserialize() is this one's: nothing throws here.)
template <class P>
class RawType : public eprosima::fastdds::dds::TopicDataType {
 public:
  using type = RawSample;  // what idl::WireType resets a refused sample to
  RawType() {
    setName(real_.getName());
    m_typeSize = real_.m_typeSize;
    m_isGetKeyDefined = real_.m_isGetKeyDefined;
  }
  bool serialize(void* data, SerializedPayload_t* payload) override {
    const auto& bytes = static_cast<RawSample*>(data)->bytes;
    if (bytes.size() > payload->max_size) return false;
    std::copy(bytes.begin(), bytes.end(), payload->data);
    payload->length = static_cast<std::uint32_t>(bytes.size());
    if (bytes.size() >= 2) payload->encapsulation = static_cast<std::uint16_t>(bytes[1]);
    return true;
  }
  bool deserialize(SerializedPayload_t* payload, void* data) override {
    auto& bytes = static_cast<RawSample*>(data)->bytes;
    bytes.assign(payload->data, payload->data + payload->length);
    return true;
  }
  std::function<std::uint32_t()> getSerializedSizeProvider(void* data) override {
    return [data] { return static_cast<std::uint32_t>(static_cast<RawSample*>(data)->bytes.size()); };
  }
  void* createData() override { return new RawSample(); }
  void deleteData(void* data) override { delete static_cast<RawSample*>(data); }
  bool getKey(void* data, InstanceHandle_t* handle, bool force_md5) override {
    if (!m_isGetKeyDefined) return false;
    *handle = InstanceHandle_t();
    auto& bytes = static_cast<RawSample*>(data)->bytes;
    SerializedPayload_t payload(static_cast<std::uint32_t>(bytes.size()));
    std::copy(bytes.begin(), bytes.end(), payload.data);
    payload.length = static_cast<std::uint32_t>(bytes.size());
    std::unique_ptr<void, std::function<void(void*)>> decoded(
        real_.createData(), [this](void* d) { real_.deleteData(d); });
    try {
      if (real_.deserialize(&payload, decoded.get())) real_.getKey(decoded.get(), handle, force_md5);
    } catch (...) {
      // Not decodable: the zero key. (The generated deserialize throws on a bad
      // encapsulation; that is what the message fuzz targets found.)
    }
    return true;
  }

 private:
  P real_;
};

/// The fuzz target name of each topic (tests/fuzz/corpus/<target>/).
const std::map<std::string, std::string>& TargetOfTopic() {
  static const std::map<std::string, std::string> kTargets = {
      {idl::kJobTopic.name, "job_spec_cdr"},
      {idl::kReachTopic.name, "reach_layer_cdr"},
      {idl::kTaskTopic.name, "task_cdr"},
      {idl::kResultTopic.name, "result_cdr"},
      {idl::kModelTopic.name, "model_cdr"},
      {idl::kWorkerStatusTopic.name, "worker_status_cdr"},
      {idl::kJobProgressTopic.name, "job_progress_cdr"},
      {idl::kJobRequestTopic.name, "job_request_cdr"},
  };
  return kTargets;
}

struct Counts {
  int seen = 0;
  int kept = 0;
  int too_big = 0;
  std::set<std::size_t> sizes;  ///< of the samples kept
};

class AnyReader {
 public:
  virtual ~AnyReader() = default;
  virtual bool Take(RawSample* s) = 0;
};
template <class R>
class ReaderOf final : public AnyReader {
 public:
  explicit ReaderOf(std::unique_ptr<R> r) : r_(std::move(r)) {}
  bool Take(RawSample* s) override { return r_->Take(s); }

 private:
  std::unique_ptr<R> r_;
};

template <class P>
std::unique_ptr<AnyReader> MakeRawReader(powerflex::dds::Node& node, const idl::TopicSpec& spec) {
  return std::make_unique<ReaderOf<powerflex::dds::Reader<RawSample>>>(
      node.MakeReader<RawSample, RawType<P>>(spec));
}

template <class P>
std::unique_ptr<powerflex::dds::Writer<RawSample>> MakeRawWriter(powerflex::dds::Node& node,
                                                      const idl::TopicSpec& spec) {
  return node.MakeWriter<RawSample, RawType<P>>(spec);
}

std::string ReadFile(const fs::path& path) {
  std::ifstream in(path, std::ios::binary);
  return std::string(std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>());
}

int Capture(powerflex::dds::Node& node, const std::string& out, int per_topic, int max_per_topic,
            std::size_t max_bytes, double seconds, const std::vector<std::string>& only) {
  std::vector<std::pair<const idl::TopicSpec*, std::unique_ptr<AnyReader>>> readers;
  readers.emplace_back(&idl::kJobTopic, MakeRawReader<msg::JobSpecPubSubType>(node, idl::kJobTopic));
  readers.emplace_back(&idl::kReachTopic,
                       MakeRawReader<msg::ReachLayerMsgPubSubType>(node, idl::kReachTopic));
  readers.emplace_back(&idl::kTaskTopic, MakeRawReader<msg::TaskMsgPubSubType>(node, idl::kTaskTopic));
  readers.emplace_back(&idl::kResultTopic,
                       MakeRawReader<msg::ResultMsgPubSubType>(node, idl::kResultTopic));
  readers.emplace_back(&idl::kModelTopic,
                       MakeRawReader<msg::ModelMsgPubSubType>(node, idl::kModelTopic));
  readers.emplace_back(&idl::kWorkerStatusTopic, MakeRawReader<msg::WorkerStatusMsgPubSubType>(
                                                     node, idl::kWorkerStatusTopic));
  readers.emplace_back(&idl::kJobProgressTopic, MakeRawReader<msg::JobProgressMsgPubSubType>(
                                                    node, idl::kJobProgressTopic));
  readers.emplace_back(&idl::kJobRequestTopic,
                       MakeRawReader<msg::JobRequestMsgPubSubType>(node, idl::kJobRequestTopic));
  if (!only.empty()) {
    readers.erase(std::remove_if(readers.begin(), readers.end(),
                                 [&](const auto& r) {
                                   return std::find(only.begin(), only.end(), r.first->name) ==
                                          only.end();
                                 }),
                  readers.end());
    if (readers.empty()) throw std::invalid_argument("--only: no such topic");
  }
  std::map<std::string, Counts> counts;
  const auto t0 = std::chrono::steady_clock::now();
  auto elapsed = [&] {
    return std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  };
  while (!runtime::StopRequested() && !node.stopped() && (seconds <= 0 || elapsed() < seconds)) {
    node.Wait(std::chrono::milliseconds(100));
    for (auto& [spec, reader] : readers) {
      RawSample s;
      while (reader->Take(&s)) {
        Counts& c = counts[spec->name];
        ++c.seen;
        if (s.bytes.size() > max_bytes) {
          ++c.too_big;
          continue;
        }
        const bool new_size = c.sizes.count(s.bytes.size()) == 0;
        if (c.kept >= max_per_topic || (c.kept >= per_topic && !new_size)) continue;
        c.sizes.insert(s.bytes.size());
        const fs::path dir = fs::path(out) / TargetOfTopic().at(spec->name);
        fs::create_directories(dir);
        const std::string bytes(s.bytes.begin(), s.bytes.end());
        const std::string stem = "ok-" + std::string(spec->name) + "-";
        int number = 0;
        bool duplicate = false;
        for (const auto& e : fs::directory_iterator(dir)) {
          if (e.path().filename().string().rfind(stem, 0) == 0) ++number;
          if (ReadFile(e.path()) == bytes) duplicate = true;
        }
        if (duplicate) continue;
        const fs::path file = dir / (stem + std::to_string(number) + ".cdr");
        std::ofstream(file, std::ios::binary)
            .write(reinterpret_cast<const char*>(s.bytes.data()),
                   static_cast<std::streamsize>(s.bytes.size()));
        ++c.kept;
      }
    }
  }
  for (const idl::TopicSpec& spec : idl::kAllTopics) {
    const Counts& c = counts[spec.name];
    std::printf("%-14s seen %6d kept %3d larger than %zu B %d\n", spec.name, c.seen, c.kept,
                max_bytes, c.too_big);
  }
  return 0;
}

int Send(powerflex::dds::Node& node, const std::string& topic, const std::string& file, double seconds) {
  std::ifstream in(file, std::ios::binary);
  if (!in) throw std::runtime_error("cannot read " + file);
  RawSample s;
  s.bytes.assign(std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>());
  std::unique_ptr<powerflex::dds::Writer<RawSample>> w;
  if (topic == idl::kJobTopic.name) w = MakeRawWriter<msg::JobSpecPubSubType>(node, idl::kJobTopic);
  if (topic == idl::kReachTopic.name)
    w = MakeRawWriter<msg::ReachLayerMsgPubSubType>(node, idl::kReachTopic);
  if (topic == idl::kTaskTopic.name) w = MakeRawWriter<msg::TaskMsgPubSubType>(node, idl::kTaskTopic);
  if (topic == idl::kResultTopic.name)
    w = MakeRawWriter<msg::ResultMsgPubSubType>(node, idl::kResultTopic);
  if (topic == idl::kModelTopic.name)
    w = MakeRawWriter<msg::ModelMsgPubSubType>(node, idl::kModelTopic);
  if (topic == idl::kWorkerStatusTopic.name)
    w = MakeRawWriter<msg::WorkerStatusMsgPubSubType>(node, idl::kWorkerStatusTopic);
  if (topic == idl::kJobProgressTopic.name)
    w = MakeRawWriter<msg::JobProgressMsgPubSubType>(node, idl::kJobProgressTopic);
  if (topic == idl::kJobRequestTopic.name)
    w = MakeRawWriter<msg::JobRequestMsgPubSubType>(node, idl::kJobRequestTopic);
  if (!w) throw std::invalid_argument("--send: unknown topic '" + topic + "'");
  // Wait (up to the time given) for a reader to match, so the sample is not lost.
  const auto t0 = std::chrono::steady_clock::now();
  auto elapsed = [&] {
    return std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  };
  while (w->Matched() == 0 && elapsed() < seconds && !runtime::StopRequested()) {
    std::this_thread::sleep_for(std::chrono::milliseconds(50));
  }
  const int matched = w->Matched();
  const bool ok = w->Write(s);
  std::printf("sent %zu bytes on %s to %d matched reader(s): %s\n", s.bytes.size(), topic.c_str(),
              matched, ok ? "ok" : "write failed");
  while (elapsed() < seconds && !runtime::StopRequested()) {
    std::this_thread::sleep_for(std::chrono::milliseconds(100));
  }
  return ok ? 0 : 1;
}

}  // namespace

int main(int argc, char** argv) {
  CLI::App app{"Records (or sends) raw powerflex payloads"};
  powerflex::dds::NodeOptions node_options;
  node_options.name = "capture-samples";
  std::string out, send, file;
  std::vector<std::string> only;
  int per_topic = 3;
  int max_per_topic = 8;
  std::size_t max_bytes = 16384;
  double seconds = 0;
  app.add_option("--domain", node_options.domain_id, "DDS domain id")->required();
  app.add_option("--prefix", node_options.topic_prefix, "topic prefix")->required();
  app.add_option("--profiles", node_options.profiles_file, "Fast DDS XML profiles file");
  app.add_option("--out", out, "capture: directory of the corpus (<target>/<topic>-<n>.cdr)");
  app.add_option("--per-topic", per_topic, "capture: samples kept per topic")->check(CLI::Range(1, 1000));
  app.add_option("--max-per-topic", max_per_topic, "capture: samples kept per topic in all")
      ->check(CLI::Range(1, 1000));
  app.add_option("--max-bytes", max_bytes, "capture: larger samples are not kept");
  app.add_option("--seconds", seconds, "capture: stop after this long (0: at SIGINT/SIGTERM); "
                                       "send: how long to wait for readers and stay");
  app.add_option("--only", only, "capture: only these topics (repeatable)");
  app.add_option("--send", send, "send: the topic (job, reach, task, ...)");
  app.add_option("--file", file, "send: the payload to send");
  CLI11_PARSE(app, argc, argv);
  try {
    if (send.empty() == out.empty()) throw std::invalid_argument("give either --out or --send");
    if (!send.empty() && file.empty()) throw std::invalid_argument("--send needs --file");
    runtime::InstallSignalHandlers();
    powerflex::dds::Node node(node_options);
    return send.empty() ? Capture(node, out, per_topic, std::max(per_topic, max_per_topic), max_bytes, seconds, only)
                        : Send(node, send, file, seconds > 0 ? seconds : 5.0);
  } catch (const std::exception& e) {
    std::fprintf(stderr, "powerflex-capture-samples: %s\n", e.what());
    return 1;
  }
}
