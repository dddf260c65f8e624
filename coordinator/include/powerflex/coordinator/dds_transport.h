#pragma once
// The service transport (service/transport.h) over DDS: tasks out (addressed by worker id,
// which the workers' content filter selects), results in (validated against the task as it
// was issued, then converted), workers known from their WorkerStatus heartbeats (a worker whose
// heartbeat is older than `lease` or that says "stopping" is lost), models out (keyed by job and
// step, RELIABLE + TRANSIENT_LOCAL).

#include <functional>
#include <map>
#include <set>
#include <memory>
#include <string>

#include "powerflex/runtime/log.h"
#include "powerflex/dds/node.h"
#include "powerflex/idl/conversion.h"
#include "powerflex/idl/powerflexPubSubTypes.h"
#include "powerflex/service/transport.h"

namespace powerflex::coordinator {

class DdsTransport final : public service::TaskSink,
                           public service::ResultSource,
                           public service::WorkerDirectory,
                           public service::ModelPublisher {
 public:
  /// `job` is the job's context; `adp` its ADP options (clamp and target transform, which
  /// travel with each model).
  DdsTransport(dds::Node* node, const idl::JobContext& job, const AdpOptions& adp,
               std::shared_ptr<spdlog::logger> log, double lease_s);

  void Send(const service::TaskAssignment& task) override;
  std::vector<service::TaskOutcome> Wait(service::Duration timeout) override;
  std::vector<service::WorkerInfo> LiveWorkers() override;
  std::vector<std::string> TakeLostWorkers() override;
  void Publish(const std::string& job_id, int step, std::uint64_t version, const Mlp& net,
               const FitSummary& fit) override;

  std::uint64_t dropped() const { return drops_.total(); }
  const runtime::DropCounter& drops() const { return drops_; }
  /// Sum of the workers' reported compute time of targets tasks over all results received
  /// (accepted or not), s.
  double workers_compute_s() const { return compute_s_; }
  /// The same for fit tasks, s.
  double workers_fit_compute_s() const { return fit_compute_s_; }
  /// Called for every published model (the coordinator writes it to the job directory).
  void set_on_publish(std::function<void(int, const Mlp&, const FitSummary&)> f) {
    on_publish_ = std::move(f);
  }
  /// After training: takes and discards results (another coordinator's, or late duplicates) so
  /// the reader's history never fills and blocks the workers' writers.
  void DrainResults();

 private:
  void PollStatus();

  dds::Node* node_;
  idl::JobContext job_;
  std::shared_ptr<spdlog::logger> log_;
  double lease_s_;
  runtime::DropCounter drops_;
  AdpModelSet staging_;  // one model at a time, for ToModelMsg
  double compute_s_ = 0.0;
  double fit_compute_s_ = 0.0;
  std::function<void(int, const Mlp&, const FitSummary&)> on_publish_;
  std::unique_ptr<dds::Writer<msg::TaskMsg>> task_writer_;
  std::unique_ptr<dds::Writer<msg::ModelMsg>> model_writer_;
  std::unique_ptr<dds::Reader<msg::ResultMsg>> result_reader_;
  std::unique_ptr<dds::Reader<msg::WorkerStatusMsg>> status_reader_;
  std::map<std::uint64_t, msg::TaskMsg> issued_;
  std::map<std::string, service::WorkerInfo> workers_;
  std::set<std::string> confirmed_;  // workers whose task reader our writer has matched
  std::vector<std::string> lost_;
};

}  // namespace powerflex::coordinator
