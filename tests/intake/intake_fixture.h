#pragma once
// What the job intake tests share: a 3-step fixed-demand job (1-D reachable sets, networks of
// one input) announced under any job id, the in-memory inboxes and a log that drops
// everything.

#include <memory>
#include <string>

#include <spdlog/sinks/null_sink.h>
#include <spdlog/spdlog.h>

#include "powerflex/core/reachable_set.h"
#include "powerflex/idl/conversion.h"
#include "powerflex/idl/inbox.h"
#include "powerflex/io/digest.h"
#include "powerflex/service/job_intake.h"
#include "test_util.h"

namespace powerflex::service::test_intake {

struct Fixture {
  ProblemConfig config;
  DriveCycle cycle = test::MakeCycle({0.0, 1.0, 2.0, 1.0});
  std::unique_ptr<VehicleModel> model;
  std::unique_ptr<ReachableSets> reach;
  std::string digest;
  Fixture() {
    model = std::make_unique<VehicleModel>(config, test::PriusEngine(), cycle);
    reach = std::make_unique<ReachableSets>(ReachableSets::Compute(*model, Mode::kFixed));
    digest = io::ConfigDigest(config);
  }
  msg::JobSpec Job(const std::string& id, std::uint64_t epoch = 1) const {
    return idl::ToJobSpec(id, epoch, config, cycle, test::PriusEngine(), Mode::kFixed);
  }
  msg::ReachLayerMsg Layer(const std::string& id, int k) const {
    return idl::ToReachLayerMsg(id, *reach, k);
  }
  msg::ModelMsg Model(const std::string& id, int k, std::uint64_t version = 1,
                      std::uint64_t seed = 1) const {
    AdpModelSet set(Mode::kFixed, 3, config.adp.clamp_nonnegative, config.adp.target_log_scale_g);
    Mlp net(1, {4});
    net.InitializeNguyenWidrow(seed);
    set.Set(k, net, FitSummary{});
    return idl::ToModelMsg(id, set, k, version, digest);
  }
};

struct Inboxes {
  idl::QueueInbox<msg::JobSpec> jobs;
  idl::QueueInbox<msg::ReachLayerMsg> reach;
  idl::QueueInbox<msg::ModelMsg> models;
  JobInboxes All() { return {&jobs, &reach, &models}; }
  // The job, all of R(0..3) and phi_2.
  void Everything(const Fixture& f, const std::string& id) {
    jobs.Push(f.Job(id));
    for (int k = 0; k <= 3; ++k) reach.Push(f.Layer(id, k));
    models.Push(f.Model(id, 2));
  }
};

inline std::shared_ptr<spdlog::logger> NullLog() {
  return std::make_shared<spdlog::logger>("test", std::make_shared<spdlog::sinks::null_sink_mt>());
}

}  // namespace powerflex::service::test_intake
