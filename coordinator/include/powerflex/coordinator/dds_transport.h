#pragma once
// The service transport (service/transport.h) over DDS, for the jobs added to it: tasks out (addressed by worker id,
// which the workers' content filter selects), results in (validated against the task as it
// was issued, then converted), workers known from their WorkerStatus heartbeats (a worker whose
// heartbeat is older than `lease` or that says "stopping" is lost), models out (one
// RELIABLE + TRANSIENT_LOCAL writer per job, so that a job retired takes its models off the
// topic, and with them what every process kept of it: RetireJob).

#include <functional>
#include <map>
#include <set>
#include <memory>
#include <string>
#include <utility>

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
  /// A transport for the jobs added with AddJob.
  DdsTransport(dds::Node* node, std::shared_ptr<spdlog::logger> log, double lease_s);
  /// A transport for one job (AddJob(job, adp)).
  DdsTransport(dds::Node* node, const idl::JobContext& job, const AdpOptions& adp,
               std::shared_ptr<spdlog::logger> log, double lease_s);

  /// A job whose tasks go out and whose results are taken: `job` its context, `adp` its ADP
  /// options (clamp and target transform, which travel with each model).
  void AddJob(const idl::JobContext& job, const AdpOptions& adp);
  /// Its later results are dropped as of no job; its published models stay on the topic.
  void RemoveJob(const std::string& job_id);
  /// RemoveJob, and its models off the topic: its model writer is deleted (late joiners get
  /// none of them; a worker drops what it held of the job once its service's writers of it
  /// are gone, service::JobCache).
  void RetireJob(const std::string& job_id);

  void Send(const service::TaskAssignment& task) override;
  std::vector<service::TaskOutcome> Wait(service::Duration timeout) override;
  std::vector<service::WorkerInfo> LiveWorkers() override;
  std::vector<std::string> TakeLostWorkers() override;
  void Publish(const std::string& job_id, int step, std::uint64_t version, const Mlp& net,
               const FitSummary& fit) override;

  std::uint64_t dropped() const { return drops_.total(); }
  /// Counts and logs a message of another topic dropped by the owner (one drop counter).
  void Drop(const std::string& topic, const std::string& sender, const std::string& why) {
    drops_.Drop(topic, sender, why);
  }
  const runtime::DropCounter& drops() const { return drops_; }
  /// Sum of the workers' reported compute time of targets tasks over all results received
  /// (accepted or not), s.
  double workers_compute_s() const { return compute_s_; }
  /// The same for fit tasks, s.
  double workers_fit_compute_s() const { return fit_compute_s_; }
  /// Called for every published model (the coordinator writes it to the job directory).
  using OnPublish =
      std::function<void(const std::string& job_id, int, const Mlp&, const FitSummary&)>;
  void set_on_publish(OnPublish f) { on_publish_ = std::move(f); }
  /// After training: takes and discards results (another coordinator's, or late duplicates) so
  /// the reader's history never fills and blocks the workers' writers.
  void DrainResults();

 private:
  void PollStatus();

  struct Job {
    idl::JobContext context;
    AdpModelSet staging;  // one model at a time, for ToModelMsg
  };

  dds::Node* node_;
  std::shared_ptr<spdlog::logger> log_;
  double lease_s_;
  runtime::DropCounter drops_;
  std::map<std::string, Job> jobs_;
  double compute_s_ = 0.0;
  double fit_compute_s_ = 0.0;
  OnPublish on_publish_;
  std::unique_ptr<dds::Writer<msg::TaskMsg>> task_writer_;
  std::map<std::string, std::unique_ptr<dds::Writer<msg::ModelMsg>>> model_writers_;  // by job
  std::unique_ptr<dds::Reader<msg::ResultMsg>> result_reader_;
  std::unique_ptr<dds::Reader<msg::WorkerStatusMsg>> status_reader_;
  std::map<std::pair<std::string, std::uint64_t>, msg::TaskMsg> issued_;  ///< by (job, task id)
  std::map<std::string, service::WorkerInfo> workers_;
  std::set<std::string> confirmed_;  // workers whose task reader our writer has matched
  std::vector<std::string> lost_;
};

}  // namespace powerflex::coordinator
