#include "powerflex/core/adp.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <limits>
#include <stdexcept>
#include <string>

#include "powerflex/core/check.h"
#include "powerflex/core/parallel_for.h"
#include "powerflex/core/rng.h"

namespace powerflex {

AdpModelSet::AdpModelSet(Mode mode, int steps, bool clamp_nonnegative, double log_scale_g)
    : mode_(mode),
      clamp_nonnegative_(clamp_nonnegative),
      log_scale_g_(log_scale_g),
      nets_(static_cast<std::size_t>(steps)),
      fits_(static_cast<std::size_t>(steps)),
      tail_start_(steps) {}

bool AdpModelSet::Complete() const {
  if (tail_start_ < steps() && tail_ == nullptr) return false;
  return std::all_of(nets_.begin(), nets_.begin() + tail_start_,
                     [](const auto& n) { return n.has_value(); });
}

void AdpModelSet::DeclareExactTail(int first) {
  PF_CHECK(first >= 0 && first <= steps());
  PF_CHECK(tail_ == nullptr || tail_->first_step() == first);
  for (int k = first; k < steps(); ++k) PF_CHECK(!Has(k));
  tail_start_ = first;
}

void AdpModelSet::SetExactTail(std::shared_ptr<const DpValueFunction> tail) {
  PF_CHECK(tail != nullptr && tail->mode() == mode_ && tail->steps() == steps());
  PF_CHECK(tail_start_ == steps() || tail_start_ == tail->first_step());
  DeclareExactTail(tail->first_step());
  tail_ = std::move(tail);
}

int ExactTailStart(const AdpOptions& adp, int steps) {
  return steps - std::min(adp.exact_tail_steps, steps);
}

std::shared_ptr<const DpValueFunction> SolveExactTail(const VehicleModel& model,
                                                      const ReachableSets& reach, Mode mode,
                                                      int threads, const DpProgress& progress) {
  const int first = ExactTailStart(model.config().adp, model.steps());
  if (first == model.steps()) return nullptr;
  return std::make_shared<const DpValueFunction>(
      SolveDp(model, reach, mode, threads, nullptr, progress, first));
}

void AdpModelSet::Set(int k, Mlp net, const FitSummary& fit) {
  PF_CHECK(k >= 0 && k < tail_start_);
  PF_CHECK(net.inputs() == Inputs(mode_));
  nets_[static_cast<std::size_t>(k)] = std::move(net);
  fits_[static_cast<std::size_t>(k)] = fit;
}

void AdpModelSet::Evaluate(int k, const Eigen::Ref<const Eigen::Matrix3Xd>& X,
                           Eigen::Ref<Eigen::VectorXd> out) const {
  if (k >= tail_start_) {
    PF_CHECK(tail_ != nullptr);
    tail_->Evaluate(k, X, out);  // the DP's own values: no clamp, no log map
    return;
  }
  const NetworkView view = NetworkAt(k);
  PF_CHECK(view);
  EvaluateNetworkView(view, X, out);  // the network, then the inverse log map and the clamp
}

NetworkView AdpModelSet::NetworkAt(int k) const {
  if (!Has(k)) return {};
  NetworkView view;
  view.net = &*nets_[static_cast<std::size_t>(k)];
  view.soc_only = mode_ == Mode::kFixed;  // fixed demand: the network sees [SoC] only
  view.clamp_nonnegative = clamp_nonnegative_;
  view.log_scale_g = log_scale_g_;
  return view;
}

std::size_t AdpModelSet::MemoryBytes() const {
  std::size_t bytes = 0;
  for (const auto& n : nets_) {
    if (!n) continue;
    bytes += static_cast<std::size_t>(n->num_params()) * sizeof(double);
    bytes += (2 * static_cast<std::size_t>(n->inputs()) + 2) * sizeof(double);  // normalisation
  }
  if (tail_ != nullptr) bytes += tail_->MemoryBytes();
  return bytes;
}

SampleFocus FocusOn(const RolloutResult& run, int steps, const AdpOptions& adp) {
  PF_CHECK(static_cast<int>(run.trajectory.size()) >= steps);
  SampleFocus focus;
  focus.fraction = adp.focus_fraction;
  focus.windows.reserve(static_cast<std::size_t>(steps));
  for (int k = 0; k < steps; ++k) {
    const State& x = run.trajectory[static_cast<std::size_t>(k)].x;
    focus.windows.push_back(StateBox{
        {x.dx_m - adp.focus_half_width_dx_m, x.dx_m + adp.focus_half_width_dx_m},
        {x.dv_mps - adp.focus_half_width_dv_mps, x.dv_mps + adp.focus_half_width_dv_mps},
        {x.soc - adp.focus_half_width_soc, x.soc + adp.focus_half_width_soc}});
  }
  return focus;
}

Eigen::Matrix3Xd DrawSamples(const ReachableSets& reach, int k, int h, std::uint64_t seed,
                             const SampleFocus* focus) {
  const ReachSampler sampler(reach, k);
  if (sampler.empty()) return Eigen::Matrix3Xd(3, 0);
  int uniform = h;
  std::optional<ReachSampler> window;
  if (focus != nullptr && focus->fraction > 0.0) {
    PF_CHECK(k >= 0 && k < static_cast<int>(focus->windows.size()));
    window.emplace(reach, k, focus->windows[static_cast<std::size_t>(k)]);
    uniform = h - static_cast<int>(std::lround(focus->fraction * h));
  }
  const std::uint64_t focus_seed = Mix64(seed ^ 0xf0c05edULL);
  Eigen::Matrix3Xd X(3, h);
  for (int l = 0; l < h; ++l) {
    const bool focused = l >= uniform;
    const ReachSampler& from = focused && !window->empty() ? *window : sampler;
    const State x = from.Draw(focused ? focus_seed : seed, static_cast<std::uint64_t>(l));
    X.col(l) << x.dx_m, x.dv_mps, x.soc;
  }
  return X;
}

LmTrainerOptions TrainerOptions(const AdpOptions& adp) {
  LmTrainerOptions o;
  o.max_iterations = adp.max_iterations;
  o.param_change_tol = adp.param_change_tol;
  o.stall_rmse_tol = adp.stall_rmse_tol_g;
  o.stall_window = adp.stall_window;
  o.fit_kernel = adp.fit_kernel;
  o.bayesian = true;
  return o;
}

namespace internal {

// Member m of an ensemble stored as one network (AdpOptions::ensemble_size = K): block m of
// each layer (rows of the first, diagonal blocks of the inner ones, columns of the output
// layer times K) and the shared output bias; the normalisation is the stored one.
namespace {
// Where member m's layer l sits in the stored network: its out x in weights start at (row,
// col); the first layer reads every input, the output layer writes the one output.
struct MemberBlock {
  Eigen::Index out, in, row, col;
};
MemberBlock BlockOf(const Mlp& member_shape, int l, int m) {
  const int last = member_shape.num_layers() - 1;
  const Eigen::Index out = member_shape.layer_sizes()[static_cast<std::size_t>(l) + 1];
  const Eigen::Index in = member_shape.layer_sizes()[static_cast<std::size_t>(l)];
  return {out, in, l == last ? 0 : m * out, l == 0 ? 0 : m * in};
}
}  // namespace

Mlp EnsembleMember(const Mlp& stored, const std::vector<int>& hidden, int K, int m) {
  Mlp member(stored.inputs(), hidden);
  const int last = member.num_layers() - 1;
  for (int l = 0; l <= last; ++l) {
    const MemberBlock blk = BlockOf(member, l, m);
    member.mutable_W(l) = stored.W(l).block(blk.row, blk.col, blk.out, blk.in);
    member.mutable_b(l) = stored.b(l).segment(blk.row, blk.out);
    if (l == last) member.mutable_W(l) *= static_cast<double>(K);
  }
  member.set_normalization(stored.normalization());
  return member;
}

// The mean of K networks of one shape and one normalisation, as one network of K times the
// widths with block-diagonal weights: exactly the members' mean output.
Mlp MergeEnsemble(const std::vector<Mlp>& members) {
  const Mlp& first = members.front();
  const int K = static_cast<int>(members.size());
  std::vector<int> hidden = first.hidden();
  for (int& w : hidden) w *= K;
  Mlp stored(first.inputs(), hidden);
  stored.mutable_params().setZero();
  const int last = stored.num_layers() - 1;
  for (int m = 0; m < K; ++m) {
    const Mlp& member = members[static_cast<std::size_t>(m)];
    for (int l = 0; l <= last; ++l) {
      const MemberBlock blk = BlockOf(first, l, m);
      Eigen::Map<Eigen::MatrixXd> stored_W = stored.mutable_W(l);
      auto W = stored_W.block(blk.row, blk.col, blk.out, blk.in);
      if (l == last) {
        W = member.W(l) / static_cast<double>(K);
        stored.mutable_b(l) += member.b(l) / static_cast<double>(K);
      } else {
        W = member.W(l);
        stored.mutable_b(l).segment(blk.row, blk.out) = member.b(l);
      }
    }
  }
  stored.set_normalization(first.normalization());
  return stored;
}

}  // namespace internal

namespace {

double Rmse(const Mlp& net, const Eigen::Ref<const Eigen::MatrixXd>& X,
            const Eigen::Ref<const Eigen::VectorXd>& y) {
  if (y.size() == 0) return std::numeric_limits<double>::quiet_NaN();
  Eigen::VectorXd out(y.size());
  MlpWorkspace ws;
  net.Evaluate(X, out, &ws);
  return std::sqrt((out - y).squaredNorm() / static_cast<double>(y.size()));
}

}  // namespace

FitProblem PrepareFit(const ProblemConfig& config, Mode mode, int k,
                      const Eigen::Ref<const Eigen::Matrix3Xd>& states,
                      const Eigen::Ref<const Eigen::VectorXd>& targets,
                      const std::vector<TargetStatus>& status, const Mlp* warm) {
  const AdpOptions& adp = config.adp;
  const int inputs = AdpModelSet::Inputs(mode);
  std::vector<Eigen::Index> valid;
  for (Eigen::Index i = 0; i < states.cols(); ++i) {
    if (status[static_cast<std::size_t>(i)] == TargetStatus::kOk) valid.push_back(i);
  }
  const Eigen::Index n_valid = static_cast<Eigen::Index>(valid.size());
  const Eigen::Index n_hold =
      static_cast<Eigen::Index>(std::floor(adp.holdout_fraction * static_cast<double>(n_valid)));
  const Eigen::Index n_train = n_valid - n_hold;
  if (n_train < 1) {
    throw std::runtime_error("step " + std::to_string(k) + ": no valid Bellman target to fit");
  }
  Eigen::MatrixXd X(inputs, n_valid);
  Eigen::VectorXd y(n_valid);
  for (Eigen::Index c = 0; c < n_valid; ++c) {
    const Eigen::Index i = valid[static_cast<std::size_t>(c)];
    if (mode == Mode::kFixed) {
      X(0, c) = states(2, i);
    } else {
      X.col(c) = states.col(i);
    }
    // The fitted quantity: V, or log(1 + V / s) (V >= 0 by construction; see AdpOptions).
    y(c) = adp.target_log_scale_g > 0.0 ? std::log1p(std::max(0.0, targets(i)) / adp.target_log_scale_g)
                                        : targets(i);
  }
  const ProblemBounds& b = config.bounds;
  Eigen::VectorXd lo(inputs);
  Eigen::VectorXd hi(inputs);
  if (mode == Mode::kFixed) {
    lo << b.soc.lo;
    hi << b.soc.hi;
  } else {
    lo << b.dx_m.lo, b.dv_mps.lo, b.soc.lo;
    hi << b.dx_m.hi, b.dv_mps.hi, b.soc.hi;
  }
  const MlpNormalization norm = NormalizationFromBounds(lo, hi, y.head(n_train));

  FitProblem problem;
  problem.X_train = X.leftCols(n_train);
  problem.y_train = y.head(n_train);
  problem.X_holdout = X.rightCols(n_hold);
  problem.y_holdout = y.tail(n_hold);
  const int K = adp.ensemble_size;
  const bool warm_ok = adp.warm_start && warm != nullptr && warm->inputs() == inputs &&
                       warm->hidden() == EnsembleHiddenLayers(adp);
  problem.start.reserve(static_cast<std::size_t>(K));
  for (int m = 0; m < K; ++m) {
    Mlp net(inputs, adp.hidden_layers);
    if (warm_ok) {
      // Member m of phi_{k+1} as the starting point, rewritten for this step's output
      // normalisation: y = off_old + sc_old (W h + b) = off_new + sc_new (W' h + b').
      const Mlp from = K == 1 ? *warm : internal::EnsembleMember(*warm, adp.hidden_layers, K, m);
      net.SetParams(from.params());
      const double sc_old = from.normalization().output_scale;
      const double off_old = from.normalization().output_offset;
      const int last = net.num_layers() - 1;
      net.mutable_W(last) *= sc_old / norm.output_scale;
      net.mutable_b(last) = (net.b(last).array() * sc_old + off_old - norm.output_offset) /
                            norm.output_scale;
    } else {
      const std::uint64_t init = Mix64(adp.seed ^ Mix64(static_cast<std::uint64_t>(k) + 0x1f17));
      net.InitializeNguyenWidrow(m == 0 ? init : Mix64(init ^ static_cast<std::uint64_t>(m)));
    }
    net.set_normalization(norm);
    problem.start.push_back(std::move(net));
  }
  return problem;
}

FitSummary FitMember(const ProblemConfig& config, const FitProblem& problem, int m,
                     Mlp* net, int threads, const LmIterationObserver& observer) {
  if (m < 0 || m >= static_cast<int>(problem.start.size())) {
    throw std::invalid_argument("FitMember: member " + std::to_string(m) + " outside [0, " +
                                std::to_string(problem.start.size()) + ")");
  }
  if (net == nullptr) throw std::invalid_argument("FitMember: null network");
  LmTrainerOptions lm = TrainerOptions(config.adp);
  lm.threads = std::clamp(threads, 1, 1024);
  *net = problem.start[static_cast<std::size_t>(m)];
  return TrainLm(problem.X_train, problem.y_train, problem.X_holdout, problem.y_holdout, lm,
                 net, observer);
}

Mlp CombineMembers(const FitProblem& problem, std::vector<Mlp> members,
                   const std::vector<FitSummary>& fits, FitSummary* summary) {
  const std::size_t K = problem.start.size();
  if (K == 0 || members.size() != K || fits.size() != K) {
    throw std::invalid_argument("CombineMembers: " + std::to_string(members.size()) +
                                " members and " + std::to_string(fits.size()) +
                                " fit summaries for an ensemble of " + std::to_string(K));
  }
  FitSummary total = fits.front();
  for (std::size_t m = 1; m < K; ++m) {
    total.iterations += fits[m].iterations;
    total.effective_params += fits[m].effective_params;
  }
  if (K == 1) {
    if (summary != nullptr) *summary = total;
    return std::move(members.front());
  }
  // The ensemble: iterations and effective parameters summed over the members, termination,
  // alpha and beta of member 0, the errors of the mean.
  Mlp stored = internal::MergeEnsemble(members);
  total.train_rmse = Rmse(stored, problem.X_train, problem.y_train);
  total.holdout_rmse = Rmse(stored, problem.X_holdout, problem.y_holdout);
  if (summary != nullptr) *summary = total;
  return stored;
}

Mlp FitStep(const ProblemConfig& config, Mode mode, int k,
            const Eigen::Ref<const Eigen::Matrix3Xd>& states,
            const Eigen::Ref<const Eigen::VectorXd>& targets,
            const std::vector<TargetStatus>& status, const Mlp* warm, FitSummary* summary,
            const LmIterationObserver& observer, int threads) {
  const FitProblem problem = PrepareFit(config, mode, k, states, targets, status, warm);
  threads = std::clamp(threads, 1, 1024);
  const std::size_t K = problem.start.size();
  std::vector<Mlp> members = problem.start;
  std::vector<FitSummary> fits(K);
  // An ensemble's members are independent fits: with at least as many members as threads
  // (and no observer, which expects one fit at a time), each member is fitted on one
  // thread and the members run side by side; a member's fit does not depend on its
  // threads, so the models are the same bits either way (and the same when the members are
  // fitted by different workers of the service, FitMember).
  const bool members_side_by_side =
      K > 1 && !observer && threads > 1 && K >= static_cast<std::size_t>(threads);
  if (members_side_by_side) {
    ParallelFor(0, static_cast<std::int64_t>(K), threads, [&](std::int64_t mi) {
      const std::size_t m = static_cast<std::size_t>(mi);
      fits[m] = FitMember(config, problem, static_cast<int>(m), &members[m], 1);
    });
  } else {
    for (std::size_t m = 0; m < K; ++m) {
      fits[m] = FitMember(config, problem, static_cast<int>(m), &members[m], threads, observer);
    }
  }
  return CombineMembers(problem, std::move(members), fits, summary);
}

void SummariseTargets(const Eigen::Ref<const Eigen::VectorXd>& targets,
                      const std::vector<TargetStatus>& status, AdpStepReport* rep) {
  rep->samples = static_cast<int>(targets.size());
  rep->dropped = 0;
  double sum = 0.0;
  rep->target_min = std::numeric_limits<double>::infinity();
  rep->target_max = -std::numeric_limits<double>::infinity();
  for (Eigen::Index i = 0; i < targets.size(); ++i) {
    if (status[static_cast<std::size_t>(i)] != TargetStatus::kOk) {
      ++rep->dropped;
      continue;
    }
    sum += targets(i);
    rep->target_min = std::min(rep->target_min, targets(i));
    rep->target_max = std::max(rep->target_max, targets(i));
  }
  rep->target_mean = sum / std::max(1, rep->samples - rep->dropped);
}

void FitAndStoreStep(const ProblemConfig& config, Mode mode, int k,
                     const Eigen::Ref<const Eigen::Matrix3Xd>& states,
                     const Eigen::Ref<const Eigen::VectorXd>& targets,
                     const std::vector<TargetStatus>& status, AdpModelSet* set,
                     AdpStepReport* rep, int threads, const Mlp* warm_without_net) {
  rep->step = k;
  SummariseTargets(targets, status, rep);
  const Mlp* warm = set->Has(k + 1) ? &set->net(k + 1) : warm_without_net;
  Mlp net = FitStep(config, mode, k, states, targets, status, warm, &rep->fit, {}, threads);
  set->Set(k, std::move(net), rep->fit);
}

AdpModelSet TrainAdpPass(const VehicleModel& model, const ReachableSets& reach, Mode mode,
                         int threads, const SampleFocus* focus, int pass,
                         std::vector<AdpStepReport>* reports, const AdpProgress& progress,
                         const std::shared_ptr<const DpValueFunction>& tail) {
  using Clock = std::chrono::steady_clock;
  const ProblemConfig& cfg = model.config();
  const int n = model.steps();
  AdpModelSet set(mode, n, cfg.adp.clamp_nonnegative, cfg.adp.target_log_scale_g);
  if ((tail == nullptr ? n : tail->first_step()) != ExactTailStart(cfg.adp, n)) {
    throw std::invalid_argument("TrainAdpPass: the exact tail given does not match "
                                "adp.exact_tail_steps = " +
                                std::to_string(cfg.adp.exact_tail_steps) + " (SolveExactTail)");
  }
  if (tail != nullptr) set.SetExactTail(tail);
  const int first_tail = set.tail_start();
  // With an exact tail and warm starts, the steps of the tail are fitted too, each to the
  // targets through V_{k+1}, warm-started from the one after it, so that phi_{N-M-1} starts
  // from a network that has followed the value function back from psi, as it would without
  // the tail; these networks are only warm starts, never stored or used for a decision (and
  // not fitted when the tail is the whole horizon).
  std::optional<Mlp> chain;
  const int first_k = cfg.adp.warm_start && first_tail > 0 ? n - 1 : first_tail - 1;
  const int fits = first_k + 1;
  for (int k = first_k; k >= 0; --k) {
    AdpStepReport rep;
    rep.step = k;
    const auto t0 = Clock::now();
    const Eigen::Matrix3Xd X =
        DrawSamples(reach, k, cfg.adp.samples_per_step, cfg.adp.seed, focus);
    if (X.cols() == 0) {
      throw std::runtime_error("R(" + std::to_string(k) + ") is empty: nothing to train on");
    }
    Eigen::VectorXd targets(X.cols());
    std::vector<Input> argmin;
    std::vector<TargetStatus> status;
    ComputeBellmanTargets(model, reach, mode, k, X, k + 1 < n ? &set : nullptr, threads, targets,
                          &argmin, &status);
    if (k >= first_tail) {
      rep.samples = static_cast<int>(X.cols());
      rep.dropped = static_cast<int>(std::count_if(
          status.begin(), status.end(), [](TargetStatus s) { return s != TargetStatus::kOk; }));
      // A step without any valid target (V_{k+1} infinite everywhere it leads) passes no warm
      // start on: the next one starts cold.
      if (rep.dropped == rep.samples) {
        chain.reset();
        continue;
      }
      chain = FitStep(cfg, mode, k, X, targets, status, chain ? &*chain : nullptr, &rep.fit, {},
                      ThreadCount(threads));
      rep.pass = pass;
      rep.warm_start_only = true;
      if (progress) progress(rep, fits);
      continue;
    }
    const auto t1 = Clock::now();
    FitAndStoreStep(cfg, mode, k, X, targets, status, &set, &rep, ThreadCount(threads),
                    k + 1 == first_tail && chain ? &*chain : nullptr);
    const auto t2 = Clock::now();
    rep.targets_s = std::chrono::duration<double>(t1 - t0).count();
    rep.fit_s = std::chrono::duration<double>(t2 - t1).count();
    rep.pass = pass;
    if (reports != nullptr) reports->push_back(rep);
    if (progress) progress(rep, fits);
  }
  return set;
}

AdpModelSet TrainAdp(const VehicleModel& model, const ReachableSets& reach, Mode mode,
                     int threads, std::vector<AdpStepReport>* reports,
                     const AdpProgress& progress, const DpProgress& tail_progress) {
  return TrainAdpWithTail(model, reach, mode, threads,
                          SolveExactTail(model, reach, mode, threads, tail_progress), reports,
                          progress);
}

AdpModelSet TrainAdpWithTail(const VehicleModel& model, const ReachableSets& reach, Mode mode,
                             int threads, const std::shared_ptr<const DpValueFunction>& tail,
                             std::vector<AdpStepReport>* reports, const AdpProgress& progress) {
  const ProblemConfig& cfg = model.config();
  if (reports != nullptr) reports->clear();
  AdpModelSet set =
      TrainAdpPass(model, reach, mode, threads, nullptr, 0, reports, progress, tail);
  for (int pass = 1; pass <= cfg.adp.focus_passes; ++pass) {
    const RolloutResult run = RunClosedLoop(model, reach, mode, InitialState(cfg, mode), set,
                                            ClosedLoopOptionsFrom(cfg));
    if (!run.feasible) break;
    const SampleFocus focus = FocusOn(run, model.steps(), cfg.adp);
    set = TrainAdpPass(model, reach, mode, threads, &focus, pass, reports, progress, tail);
  }
  return set;
}

}  // namespace powerflex
