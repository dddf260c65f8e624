#include "powerflex/service/training_loop.h"

#include <algorithm>
#include <chrono>
#include <limits>
#include <stdexcept>
#include <utility>

namespace powerflex::service {

bool DistributedTrainingOptions::IsValid(std::string* error) const {
  auto fail = [&](std::string why) {
    if (error != nullptr) *error = std::move(why);
    return false;
  };
  if (job_id.empty()) return fail("DistributedTrainingOptions.job_id is empty: must be set");
  if (model_version < 1) {
    return fail("DistributedTrainingOptions.model_version = 0: must be >= 1");
  }
  if (poll_interval <= Duration::zero()) {
    return fail("DistributedTrainingOptions.poll_interval = " +
                std::to_string(std::chrono::duration<double>(poll_interval).count()) +
                " s: must be > 0");
  }
  if (fit_threads < 1 || fit_threads > 1024) {
    return fail("DistributedTrainingOptions.fit_threads = " + std::to_string(fit_threads) +
                ": must be in [1, 1024]");
  }
  return scheduler.IsValid(error);
}

std::string InProcessOnlyOption(const ProblemConfig& config) {
  if (config.adp.focus_passes > 0) {
    return "adp.focus_passes = " + std::to_string(config.adp.focus_passes) +
           ": sampling along the controller's run is trained by `powerflex solve` only (set "
           "adp.focus_passes = 0)";
  }
  if (config.adp.exact_tail_steps > 0) {
    return "adp.exact_tail_steps = " + std::to_string(config.adp.exact_tail_steps) +
           ": the exact tail is trained by `powerflex solve` only; workers and controllers "
           "do not solve it yet (set adp.exact_tail_steps = 0)";
  }
  return {};
}

AdpModelSet RunDistributedTraining(const VehicleModel& model, const ReachableSets& reach,
                                   Mode mode, const DistributedTrainingOptions& options,
                                   const ServiceTransport& transport, const Clock& clock,
                                   std::vector<AdpStepReport>* reports,
                                   const DistributedCallbacks& callbacks,
                                   const AdpModelSet* resume) {
  std::string error;
  if (!options.IsValid(&error)) throw std::invalid_argument(error);
  if (transport.tasks == nullptr || transport.results == nullptr ||
      transport.workers == nullptr || transport.models == nullptr) {
    throw std::invalid_argument("RunDistributedTraining: the transport has a null interface");
  }
  const ProblemConfig& cfg = model.config();
  if (const std::string why = InProcessOnlyOption(cfg); !why.empty()) {
    throw std::invalid_argument(why);
  }
  const int n = model.steps();
  AdpModelSet set(mode, n, cfg.adp.clamp_nonnegative, cfg.adp.target_log_scale_g);
  if (reports != nullptr) reports->clear();

  int k = n - 1;
  if (resume != nullptr) {
    if (resume->mode() != mode || resume->steps() != n ||
        resume->clamp_nonnegative() != cfg.adp.clamp_nonnegative ||
        resume->log_scale_g() != cfg.adp.target_log_scale_g) {
      throw std::invalid_argument(
          "RunDistributedTraining: the resume set does not belong to this job (mode, steps "
          "or target options differ)");
    }
    for (; k >= 0 && resume->Has(k); --k) {
      set.Set(k, resume->net(k), resume->fit(k));
      transport.models->Publish(options.job_id, k, options.model_version, set.net(k), set.fit(k));
    }
  }

  StepScheduler scheduler(options.scheduler, clock);
  auto stop = [&] { return callbacks.should_stop && callbacks.should_stop(); };
  // Moves tasks and results between the scheduler and the transport until the phase is
  // complete; false if asked to stop first.
  auto run_phase = [&]() -> bool {
    while (!scheduler.Complete()) {
      if (stop()) return false;
      for (const std::string& id : transport.workers->TakeLostWorkers()) {
        scheduler.OnWorkerLost(id);
      }
      scheduler.UpdateWorkers(transport.workers->LiveWorkers());
      for (const TaskAssignment& task : scheduler.Dispatch()) transport.tasks->Send(task);
      if (callbacks.on_poll) callbacks.on_poll(scheduler.Progress());
      for (const TaskOutcome& o : transport.results->Wait(options.poll_interval)) {
        scheduler.OnResult(o);
      }
      if (scheduler.Failed()) throw std::runtime_error(scheduler.failure());
    }
    return true;
  };
  for (; k >= 0; --k) {
    AdpStepReport rep;
    rep.step = k;
    const TimePoint t0 = clock.Now();
    Eigen::Matrix3Xd drawn = DrawSamples(reach, k, cfg.adp.samples_per_step, cfg.adp.seed);
    if (drawn.cols() == 0) {
      throw std::runtime_error("R(" + std::to_string(k) + ") is empty: nothing to train on");
    }
    scheduler.BeginStep(options.job_id, k, std::move(drawn));
    if (!run_phase()) return set;
    const TimePoint t1 = clock.Now();
    // From here on exactly TrainAdp's arithmetic (core/src/adp.cc).
    const Eigen::Matrix3Xd& X = scheduler.states();
    const Eigen::VectorXd& targets = scheduler.targets();
    const std::vector<TargetStatus>& status = scheduler.status();
    if (options.fits_on_workers) {
      // FitStep split where it is independent: PrepareFit here (the members' start networks
      // and normalisation), FitMember on the workers (each warm-starts from the phi_{k+1}
      // published to them), CombineMembers here.
      rep.step = k;
      SummariseTargets(targets, status, &rep);
      const FitProblem problem =
          PrepareFit(cfg, mode, k, X, targets, status, set.Has(k + 1) ? &set.net(k + 1) : nullptr);
      scheduler.BeginFit(static_cast<int>(problem.start.size()),
                         static_cast<int>(problem.start.front().num_params()));
      if (!run_phase()) return set;
      std::vector<Mlp> members = problem.start;
      for (std::size_t m = 0; m < members.size(); ++m) {
        members[m].SetParams(scheduler.member_params()[m]);
      }
      Mlp net = CombineMembers(problem, std::move(members), scheduler.member_fits(), &rep.fit);
      set.Set(k, std::move(net), rep.fit);
    } else {
      FitAndStoreStep(cfg, mode, k, X, targets, status, &set, &rep, options.fit_threads);
    }
    const TimePoint t2 = clock.Now();
    rep.targets_s = std::chrono::duration<double>(t1 - t0).count();
    rep.fit_s = std::chrono::duration<double>(t2 - t1).count();
    if (reports != nullptr) reports->push_back(rep);
    // The step's record before its model: the coordinator checkpoints on publish, and a record
    // without its checkpoint is dropped on resume, while a checkpoint without its record would
    // leave fits.csv without that step for good.
    if (callbacks.on_step) callbacks.on_step(rep, n);
    transport.models->Publish(options.job_id, k, options.model_version, set.net(k), rep.fit);
  }
  return set;
}

}  // namespace powerflex::service
