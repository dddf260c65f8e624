// service::TaskProcessor (a worker's tasks) with the in-memory inboxes and a ManualClock:
// results equal the kernel run directly on the sender's R(k) and models, tasks wait for their
// inputs and are answered kResultMissingInputs after the timeout, foreign and excess tasks
// are dropped.
#include "powerflex/service/task_processor.h"

#include <gtest/gtest.h>

#include <limits>
#include <memory>
#include <string>
#include <vector>

#include <spdlog/sinks/null_sink.h>

#include "powerflex/core/adp.h"
#include "powerflex/core/reachable_set.h"
#include "powerflex/io/digest.h"
#include "test_util.h"

namespace powerflex::service {
namespace {

std::shared_ptr<spdlog::logger> NullLog() {
  return std::make_shared<spdlog::logger>("test", std::make_shared<spdlog::sinks::null_sink_mt>());
}

// A 3-step fixed-demand job with its R(k) and a network for phi_2.
struct Job {
  ProblemConfig config;
  DriveCycle cycle = test::MakeCycle({0.0, 1.0, 2.0, 1.0});
  std::unique_ptr<VehicleModel> model;
  std::unique_ptr<ReachableSets> reach;
  AdpModelSet models{Mode::kFixed, 3};
  Job() {
    config.adp.hidden_layers = {4};  // phi_2's shape, so that a fit of step 1 warm-starts from it
    model = std::make_unique<VehicleModel>(config, test::PriusEngine(), cycle);
    reach = std::make_unique<ReachableSets>(ReachableSets::Compute(*model, Mode::kFixed));
    models = AdpModelSet(Mode::kFixed, 3, config.adp.clamp_nonnegative,
                         config.adp.target_log_scale_g);
    Mlp net(1, {4});
    net.InitializeNguyenWidrow(5);
    MlpNormalization norm;
    norm.input_offset = Eigen::VectorXd::Constant(1, 0.6);
    norm.input_scale = Eigen::VectorXd::Constant(1, 0.1);
    norm.output_offset = 20.0;
    norm.output_scale = 5.0;
    net.set_normalization(norm);
    models.Set(2, net, FitSummary{});
  }
  // States of step k inside R(k), in SoC.
  Eigen::Matrix3Xd States(int k, int count) const {
    const ReachReport r = reach->Report(k);
    Eigen::Matrix3Xd x = Eigen::Matrix3Xd::Zero(3, count);
    for (int i = 0; i < count; ++i) {
      x(2, i) = r.soc_min + (r.soc_max - r.soc_min) * (i + 0.5) / count;
    }
    return x;
  }
};

struct Wiring {
  Job job;
  idl::QueueInbox<msg::JobSpec> jobs;
  idl::QueueInbox<msg::ReachLayerMsg> layers;
  idl::QueueInbox<msg::ModelMsg> nets;
  idl::QueueInbox<msg::TaskMsg> tasks;
  idl::VectorOutbox<msg::ResultMsg> results;
  runtime::DropCounter drops{NullLog()};
  ManualClock clock;
  JobIntake intake{{}, &drops, NullLog()};
  TaskProcessor processor;
  explicit Wiring(TaskProcessorOptions o = Options())
      : processor(o, &clock, &drops, NullLog()) {}
  static TaskProcessorOptions Options() {
    TaskProcessorOptions o;
    o.worker_id = "w1";
    o.missing_inputs_timeout_s = 5.0;
    return o;
  }
  void AnnounceJob() {
    jobs.Push(idl::ToJobSpec("job-1", 1, job.config, job.cycle, test::PriusEngine(),
                             Mode::kFixed));
    for (int k = 0; k <= 3; ++k) layers.Push(idl::ToReachLayerMsg("job-1", *job.reach, k));
    nets.Push(idl::ToModelMsg("job-1", job.models, 2, 1, io::ConfigDigest(job.config)));
  }
  void Step() {
    intake.Poll({&jobs, &layers, &nets});
    processor.Take(tasks);
    processor.Process(intake, results);
  }
  void Task(int step, std::uint64_t id, const Eigen::Matrix3Xd& x, const std::string& to = "w1") {
    tasks.Push(idl::ToTaskMsg("job-1", step, id, 0, to, 0, x));
  }
};

TEST(TaskProcessorTest, ResultsAreTheKernelsOnTheSendersInputs) {
  Wiring w;
  w.AnnounceJob();
  const Eigen::Matrix3Xd x2 = w.job.States(2, 7);
  const Eigen::Matrix3Xd x1 = w.job.States(1, 5);
  w.Task(2, 11, x2);  // needs R(3) only (phi_3 = psi)
  w.Task(1, 12, x1);  // needs phi_2
  w.Step();
  ASSERT_EQ(w.results.sent.size(), 2u);
  EXPECT_EQ(w.processor.done(), 2u);
  EXPECT_EQ(w.drops.total(), 0u);
  for (const auto& [m, step, x, phi] :
       {std::tuple{w.results.sent[0], 2, x2, static_cast<const CostToGo*>(nullptr)},
        std::tuple{w.results.sent[1], 1, x1, static_cast<const CostToGo*>(&w.job.models)}}) {
    ASSERT_EQ(m.status(), idl::kResultOk);
    const idl::TaskResult r = idl::FromResultMsg(m);
    Eigen::VectorXd expected(x.cols());
    std::vector<Input> argmin;
    std::vector<TargetStatus> status;
    ComputeBellmanTargets(*w.job.model, *w.job.reach, Mode::kFixed, step, x, phi, 1, expected,
                          &argmin, &status);
    ASSERT_EQ(r.targets.size(), expected.size());
    int ok = 0;
    for (Eigen::Index i = 0; i < expected.size(); ++i) {
      if (status[static_cast<std::size_t>(i)] == TargetStatus::kOk) {
        EXPECT_EQ(r.targets(i), expected(i)) << "step " << step << " sample " << i;
        ++ok;
      }
      EXPECT_EQ(r.sample_status[static_cast<std::size_t>(i)], status[static_cast<std::size_t>(i)]);
      EXPECT_EQ(r.argmin[static_cast<std::size_t>(i)].w_e_rad_s,
                argmin[static_cast<std::size_t>(i)].w_e_rad_s);
    }
    EXPECT_EQ(ok, x.cols()) << "step " << step << ": every state inside R(k) has a target";
  }
}

TEST(TaskProcessorTest, ATaskWaitsForItsInputsThenIsAnsweredMissingInputs) {
  Wiring w;
  w.Task(1, 21, w.job.States(1, 3));  // before the job: held
  w.Step();
  EXPECT_EQ(w.processor.held(), 1u);
  EXPECT_TRUE(w.results.sent.empty());
  w.AnnounceJob();
  w.Task(0, 22, w.job.States(0, 3));  // phi_1 never comes
  w.Step();
  ASSERT_EQ(w.results.sent.size(), 1u);  // task 21 (phi_2 is here)
  EXPECT_EQ(w.results.sent[0].task_id(), 21u);
  EXPECT_EQ(w.processor.held(), 1u);
  w.clock.Advance(std::chrono::seconds(4));
  w.Step();
  EXPECT_EQ(w.results.sent.size(), 1u);  // not yet: 4 s of 5
  w.clock.Advance(std::chrono::seconds(2));
  w.Step();
  ASSERT_EQ(w.results.sent.size(), 2u);
  EXPECT_EQ(w.results.sent[1].task_id(), 22u);
  EXPECT_EQ(w.results.sent[1].status(), idl::kResultMissingInputs);
  EXPECT_EQ(w.processor.held(), 0u);
  EXPECT_EQ(w.processor.done(), 1u);
}

TEST(TaskProcessorTest, ForeignTasksAreIgnoredAndTasksBeyondTheCapDropped) {
  TaskProcessorOptions o = Wiring::Options();
  o.max_pending = 2;
  Wiring w(o);
  w.AnnounceJob();
  w.Task(2, 31, w.job.States(2, 2), "w2");  // another worker's: not held, not counted
  w.Task(2, 32, w.job.States(2, 2));
  w.Task(2, 33, w.job.States(2, 2));
  w.Task(2, 34, w.job.States(2, 2));  // beyond the cap of 2
  w.Step();
  EXPECT_EQ(w.results.sent.size(), 2u);
  EXPECT_EQ(w.drops.by_topic().at("task"), 1u);
  // A task of no job, after the timeout, is dropped (not answered: there is no job to name).
  Wiring none;
  none.Task(1, 41, none.job.States(1, 2));
  none.Step();
  none.clock.Advance(std::chrono::seconds(6));
  none.Step();
  EXPECT_TRUE(none.results.sent.empty());
  EXPECT_EQ(none.drops.by_topic().at("task"), 1u);
  EXPECT_EQ(none.processor.held(), 0u);
}

TEST(TaskProcessorTest, AFitTaskIsFitStepWarmStartedFromTheReceivedNetwork) {
  Wiring w;
  w.AnnounceJob();
  const Eigen::Matrix3Xd x = w.job.States(1, 40);
  Eigen::VectorXd targets(x.cols());
  std::vector<TargetStatus> status(static_cast<std::size_t>(x.cols()), TargetStatus::kOk);
  for (Eigen::Index i = 0; i < x.cols(); ++i) targets(i) = 30.0 - 20.0 * x(2, i);
  status[3] = TargetStatus::kNoAdmissibleInput;
  targets(3) = std::numeric_limits<double>::quiet_NaN();
  w.tasks.Push(idl::ToFitTaskMsg("job-1", 1, 51, 0, "w1", 0, x, targets, status));
  w.Step();
  ASSERT_EQ(w.results.sent.size(), 1u);
  const msg::ResultMsg& m = w.results.sent[0];
  ASSERT_EQ(m.status(), idl::kResultOk) << m.error_message();
  EXPECT_EQ(w.processor.fits_done(), 1u);
  const idl::FitResult r = idl::FromFitResultMsg(m);
  // The coordinator's own fit of the step (one member: FitStep's network), warm-started from
  // phi_2 as the coordinator holds it.
  FitSummary expected_fit;
  const Mlp expected = FitStep(w.job.config, Mode::kFixed, 1, x, targets, status,
                               &w.job.models.net(2), &expected_fit);
  EXPECT_EQ(r.params, expected.params());
  EXPECT_EQ(r.fit.iterations, expected_fit.iterations);
  EXPECT_EQ(r.fit.train_rmse, expected_fit.train_rmse);
  EXPECT_EQ(r.fit.termination, expected_fit.termination);
  // The warm start mattered: a cold fit ends elsewhere.
  const Mlp cold = FitStep(w.job.config, Mode::kFixed, 1, x, targets, status, nullptr, nullptr);
  EXPECT_NE(r.params, cold.params());
}

TEST(TaskProcessorTest, AFitTaskWaitsForPhiAndAMemberBeyondTheEnsembleIsAnError) {
  Wiring w;
  const Eigen::Matrix3Xd x = w.job.States(0, 10);
  const Eigen::VectorXd targets = Eigen::VectorXd::Constant(10, 5.0);
  const std::vector<TargetStatus> status(10, TargetStatus::kOk);
  w.AnnounceJob();
  // Step 0 needs phi_1, which never comes: held, then answered missing inputs.
  w.tasks.Push(idl::ToFitTaskMsg("job-1", 0, 61, 0, "w1", 0, x, targets, status));
  // The job's ensemble has one member: member 1 does not exist.
  w.tasks.Push(idl::ToFitTaskMsg("job-1", 1, 62, 0, "w1", 1, x, targets, status));
  w.Step();
  ASSERT_EQ(w.results.sent.size(), 1u);
  EXPECT_EQ(w.results.sent[0].task_id(), 62u);
  EXPECT_EQ(w.results.sent[0].status(), idl::kResultComputeError);
  EXPECT_NE(std::string(w.results.sent[0].error_message()).find("adp.ensemble_size = 1"),
            std::string::npos)
      << w.results.sent[0].error_message();
  w.clock.Advance(std::chrono::seconds(6));
  w.Step();
  ASSERT_EQ(w.results.sent.size(), 2u);
  EXPECT_EQ(w.results.sent[1].task_id(), 61u);
  EXPECT_EQ(w.results.sent[1].status(), idl::kResultMissingInputs);
  EXPECT_EQ(w.results.sent[1].kind(), idl::kTaskFit);
}

TEST(TaskProcessorTest, OptionsAreChecked) {
  ManualClock clock;
  runtime::DropCounter drops(NullLog());
  TaskProcessorOptions o = Wiring::Options();
  o.worker_id = "no spaces";
  EXPECT_THROW(TaskProcessor(o, &clock, &drops, NullLog()), std::invalid_argument);
  o = Wiring::Options();
  o.missing_inputs_timeout_s = 0.0;
  EXPECT_THROW(TaskProcessor(o, &clock, &drops, NullLog()), std::invalid_argument);
  o = Wiring::Options();
  o.threads = 0;
  EXPECT_THROW(TaskProcessor(o, &clock, &drops, NullLog()), std::invalid_argument);
  EXPECT_THROW(TaskProcessor(Wiring::Options(), nullptr, &drops, NullLog()),
               std::invalid_argument);
}

}  // namespace
}  // namespace powerflex::service
