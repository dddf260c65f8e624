#include "powerflex/service/job_training.h"

#include <chrono>
#include <stdexcept>
#include <utility>

namespace powerflex::service {
namespace {

const DistributedTrainingOptions& Checked(const DistributedTrainingOptions& options,
                                          const ProblemConfig& config) {
  std::string error;
  if (!options.IsValid(&error)) throw std::invalid_argument(error);
  if (const std::string why = InProcessOnlyOption(config); !why.empty()) {
    throw std::invalid_argument(why);
  }
  return options;
}

double Seconds(Duration d) { return std::chrono::duration<double>(d).count(); }

}  // namespace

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

JobTraining::JobTraining(const VehicleModel& model, const ReachableSets& reach, Mode mode,
                         const DistributedTrainingOptions& options, ModelPublisher* models,
                         const Clock& clock, std::vector<AdpStepReport>* reports,
                         AdpProgress on_step, const AdpModelSet* resume)
    : model_(model),
      reach_(reach),
      mode_(mode),
      options_(Checked(options, model.config())),
      models_(models),
      clock_(clock),
      reports_(reports),
      on_step_(std::move(on_step)),
      set_(mode, model.steps(), model.config().adp.clamp_nonnegative,
           model.config().adp.target_log_scale_g),
      scheduler_(options.scheduler, clock) {
  if (models_ == nullptr) throw std::invalid_argument("JobTraining: null model publisher");
  const ProblemConfig& cfg = model_.config();
  const int n = model_.steps();
  if (reports_ != nullptr) reports_->clear();
  step_ = n - 1;
  if (resume != nullptr) {
    if (resume->mode() != mode_ || resume->steps() != n ||
        resume->clamp_nonnegative() != cfg.adp.clamp_nonnegative ||
        resume->log_scale_g() != cfg.adp.target_log_scale_g) {
      throw std::invalid_argument(
          "JobTraining: the resume set of job " + options_.job_id +
          " does not belong to it (mode, steps or target options differ)");
    }
    for (; step_ >= 0 && resume->Has(step_); --step_) {
      set_.Set(step_, resume->net(step_), resume->fit(step_));
      models_->Publish(options_.job_id, step_, options_.model_version, set_.net(step_),
                       set_.fit(step_));
      ++resumed_;
    }
  }
  if (step_ >= 0) BeginStep();
}

int JobTraining::steps_trained() const {
  return model_.steps() - 1 - step_;
}

void JobTraining::BeginStep() {
  const ProblemConfig& cfg = model_.config();
  rep_ = AdpStepReport{};
  rep_.step = step_;
  problem_.reset();
  t_step_ = clock_.Now();
  Eigen::Matrix3Xd drawn = DrawSamples(reach_, step_, cfg.adp.samples_per_step, cfg.adp.seed);
  if (drawn.cols() == 0) {
    throw std::runtime_error("R(" + std::to_string(step_) + ") is empty: nothing to train on");
  }
  scheduler_.BeginStep(options_.job_id, step_, std::move(drawn));
}

void JobTraining::Advance() {
  while (!Done()) {
    if (scheduler_.Failed()) throw std::runtime_error(scheduler_.failure());
    if (!scheduler_.Complete()) return;
    const ProblemConfig& cfg = model_.config();
    const int k = step_;
    if (scheduler_.phase() == TaskKind::kTargets) {
      t_fit_ = clock_.Now();
      // From here on exactly TrainAdp's arithmetic (core/src/adp.cc).
      const Eigen::Matrix3Xd& X = scheduler_.states();
      const Eigen::VectorXd& targets = scheduler_.targets();
      const std::vector<TargetStatus>& status = scheduler_.status();
      if (!options_.fits_on_workers) {
        FitAndStoreStep(cfg, mode_, k, X, targets, status, &set_, &rep_, options_.fit_threads);
        FinishStep();
        continue;
      }
      // FitStep split where it is independent: PrepareFit here (the members' start networks
      // and normalisation), FitMember on the workers (each warm-starts from the phi_{k+1}
      // published to them), CombineMembers when all are back.
      SummariseTargets(targets, status, &rep_);
      problem_.emplace(
          PrepareFit(cfg, mode_, k, X, targets, status, set_.Has(k + 1) ? &set_.net(k + 1) : nullptr));
      scheduler_.BeginFit(static_cast<int>(problem_->start.size()),
                          static_cast<int>(problem_->start.front().num_params()));
      continue;
    }
    std::vector<Mlp> members = problem_->start;
    for (std::size_t m = 0; m < members.size(); ++m) {
      members[m].SetParams(scheduler_.member_params()[m]);
    }
    Mlp net = CombineMembers(*problem_, std::move(members), scheduler_.member_fits(), &rep_.fit);
    set_.Set(k, std::move(net), rep_.fit);
    problem_.reset();
    FinishStep();
  }
}

void JobTraining::FinishStep() {
  const int k = step_;
  const TimePoint t2 = clock_.Now();
  rep_.step = k;
  rep_.targets_s = Seconds(t_fit_ - t_step_);
  rep_.fit_s = Seconds(t2 - t_fit_);
  if (reports_ != nullptr) reports_->push_back(rep_);
  // The step's record before its model: the coordinator checkpoints on publish, and a record
  // without its checkpoint is dropped on resume, while a checkpoint without its record would
  // leave fits.csv without that step for good.
  if (on_step_) on_step_(rep_, model_.steps());
  models_->Publish(options_.job_id, k, options_.model_version, set_.net(k), rep_.fit);
  --step_;
  if (step_ >= 0) BeginStep();
}

}  // namespace powerflex::service
