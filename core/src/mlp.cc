#include "powerflex/core/mlp.h"

#include <algorithm>
#include <cmath>
#include <sstream>
#include <stdexcept>
#include <string>
#include <utility>

#include "powerflex/core/check.h"
#include "powerflex/core/rng.h"

namespace powerflex {
namespace internal {
namespace {

// Output offset (mean) and scale (population standard deviation, 1 if it is 0) of y.
std::pair<double, double> OutputMap(const Eigen::Ref<const Eigen::VectorXd>& y) {
  const double n = static_cast<double>(y.size());
  const double mean = y.sum() / n;
  const double std_dev = std::sqrt((y.array() - mean).square().sum() / n);
  return {mean, std_dev > 0.0 ? std_dev : 1.0};
}

std::string Num(double x) {
  std::ostringstream os;
  os.precision(17);
  os << x;
  return os.str();
}

}  // namespace
}  // namespace internal

MlpNormalization NormalizationFromData(const Eigen::Ref<const Eigen::MatrixXd>& X,
                                       const Eigen::Ref<const Eigen::VectorXd>& y) {
  if (X.cols() == 0) throw std::invalid_argument("NormalizationFromData: X has no samples");
  if (y.size() != X.cols()) {
    throw std::invalid_argument("NormalizationFromData: y has " + std::to_string(y.size()) +
                                " values, X has " + std::to_string(X.cols()) + " samples");
  }
  if (!X.allFinite() || !y.allFinite()) {
    throw std::invalid_argument("NormalizationFromData: non-finite value in X or y");
  }
  MlpNormalization norm;
  const Eigen::VectorXd lo = X.rowwise().minCoeff();
  const Eigen::VectorXd hi = X.rowwise().maxCoeff();
  norm.input_offset = 0.5 * (lo + hi);
  norm.input_scale = 0.5 * (hi - lo);
  for (Eigen::Index i = 0; i < norm.input_scale.size(); ++i) {
    if (!(norm.input_scale(i) > 0.0)) norm.input_scale(i) = 1.0;  // constant input
  }
  std::tie(norm.output_offset, norm.output_scale) = internal::OutputMap(y);
  return norm;
}

MlpNormalization NormalizationFromBounds(const Eigen::Ref<const Eigen::VectorXd>& lo,
                                         const Eigen::Ref<const Eigen::VectorXd>& hi,
                                         const Eigen::Ref<const Eigen::VectorXd>& y) {
  if (lo.size() != hi.size()) {
    throw std::invalid_argument("NormalizationFromBounds: lo has size " +
                                std::to_string(lo.size()) + ", hi has size " +
                                std::to_string(hi.size()));
  }
  if (y.size() == 0) throw std::invalid_argument("NormalizationFromBounds: y is empty");
  if (!lo.allFinite() || !hi.allFinite() || !y.allFinite()) {
    throw std::invalid_argument("NormalizationFromBounds: non-finite value in lo, hi or y");
  }
  MlpNormalization norm;
  norm.input_offset = 0.5 * (lo + hi);
  norm.input_scale = 0.5 * (hi - lo);
  for (Eigen::Index i = 0; i < lo.size(); ++i) {
    if (hi(i) < lo(i)) {
      throw std::invalid_argument("NormalizationFromBounds: input " + std::to_string(i) +
                                  " has hi = " + internal::Num(hi(i)) +
                                  " < lo = " + internal::Num(lo(i)));
    }
    if (!(norm.input_scale(i) > 0.0)) norm.input_scale(i) = 1.0;  // degenerate box side
  }
  std::tie(norm.output_offset, norm.output_scale) = internal::OutputMap(y);
  return norm;
}

MlpWorkspace::MlpWorkspace(const Mlp& net, Eigen::Index max_samples) {
  PF_CHECK(max_samples >= 0);
  Prepare(net, max_samples, /*with_deltas=*/true);
}

void MlpWorkspace::Prepare(const Mlp& net, Eigen::Index n, bool with_deltas) {
  const std::vector<int>& sizes = net.layer_sizes();
  const std::size_t num_buffers = sizes.size();  // L + 1
  if (activations_.size() != num_buffers) activations_.resize(num_buffers);
  for (std::size_t k = 0; k < num_buffers; ++k) {
    Eigen::MatrixXd& a = activations_[k];
    if (a.rows() != sizes[k] || a.cols() < n) a.resize(sizes[k], n);
  }
  if (!with_deltas) return;
  if (deltas_.size() != num_buffers - 1) deltas_.resize(num_buffers - 1);
  for (std::size_t k = 1; k + 1 < num_buffers; ++k) {
    Eigen::MatrixXd& d = deltas_[k];
    if (d.rows() != sizes[k] || d.cols() < n) d.resize(sizes[k], n);
  }
}

Mlp::Mlp(int inputs, std::vector<int> hidden) {
  if (inputs < 1) {
    throw std::invalid_argument("Mlp: inputs = " + std::to_string(inputs) + ": must be >= 1");
  }
  for (std::size_t i = 0; i < hidden.size(); ++i) {
    if (hidden[i] < 1) {
      throw std::invalid_argument("Mlp: hidden[" + std::to_string(i) +
                                  "] = " + std::to_string(hidden[i]) + ": must be >= 1");
    }
  }
  layer_sizes_.reserve(hidden.size() + 2);
  layer_sizes_.push_back(inputs);
  layer_sizes_.insert(layer_sizes_.end(), hidden.begin(), hidden.end());
  layer_sizes_.push_back(1);

  Eigen::Index total = 0;
  for (int l = 0; l < num_layers(); ++l) {
    offsets_.push_back(total);
    const Eigen::Index in = layer_sizes_[static_cast<std::size_t>(l)];
    const Eigen::Index out = layer_sizes_[static_cast<std::size_t>(l) + 1];
    total += out * (in + 1);
  }
  params_ = Eigen::VectorXd::Zero(total);
  normalization_.input_offset = Eigen::VectorXd::Zero(inputs);
  normalization_.input_scale = Eigen::VectorXd::Ones(inputs);
}

std::vector<int> Mlp::hidden() const {
  return std::vector<int>(layer_sizes_.begin() + 1, layer_sizes_.end() - 1);
}

void Mlp::SetParams(const Eigen::Ref<const Eigen::VectorXd>& params) {
  if (params.size() != num_params()) {
    throw std::invalid_argument("Mlp::SetParams: got " + std::to_string(params.size()) +
                                " parameters, the network has " + std::to_string(num_params()));
  }
  params_ = params;
}

Eigen::Index Mlp::ParamOffset(int l) const {
  PF_CHECK(l >= 0 && l < num_layers());
  return offsets_[static_cast<std::size_t>(l)];
}

Eigen::Map<const Eigen::MatrixXd> Mlp::W(int l) const {
  PF_CHECK(l >= 0 && l < num_layers());
  const std::size_t k = static_cast<std::size_t>(l);
  return Eigen::Map<const Eigen::MatrixXd>(params_.data() + offsets_[k], layer_sizes_[k + 1],
                                           layer_sizes_[k]);
}

Eigen::Map<const Eigen::VectorXd> Mlp::b(int l) const {
  PF_CHECK(l >= 0 && l < num_layers());
  const std::size_t k = static_cast<std::size_t>(l);
  const Eigen::Index out = layer_sizes_[k + 1];
  return Eigen::Map<const Eigen::VectorXd>(params_.data() + offsets_[k] + out * layer_sizes_[k],
                                           out);
}

Eigen::Map<Eigen::MatrixXd> Mlp::mutable_W(int l) {
  PF_CHECK(l >= 0 && l < num_layers());
  const std::size_t k = static_cast<std::size_t>(l);
  return Eigen::Map<Eigen::MatrixXd>(params_.data() + offsets_[k], layer_sizes_[k + 1],
                                     layer_sizes_[k]);
}

Eigen::Map<Eigen::VectorXd> Mlp::mutable_b(int l) {
  PF_CHECK(l >= 0 && l < num_layers());
  const std::size_t k = static_cast<std::size_t>(l);
  const Eigen::Index out = layer_sizes_[k + 1];
  return Eigen::Map<Eigen::VectorXd>(params_.data() + offsets_[k] + out * layer_sizes_[k], out);
}

void Mlp::set_normalization(const MlpNormalization& normalization) {
  const Eigen::Index n = inputs();
  auto check_size = [n](const Eigen::VectorXd& v, const char* name) {
    if (v.size() != 0 && v.size() != n) {
      throw std::invalid_argument(std::string("MlpNormalization.") + name + " has size " +
                                  std::to_string(v.size()) +
                                  ": must be 0 or inputs = " + std::to_string(n));
    }
  };
  check_size(normalization.input_offset, "input_offset");
  check_size(normalization.input_scale, "input_scale");
  MlpNormalization norm = normalization;
  if (norm.input_offset.size() == 0) norm.input_offset = Eigen::VectorXd::Zero(n);
  if (norm.input_scale.size() == 0) norm.input_scale = Eigen::VectorXd::Ones(n);
  for (Eigen::Index i = 0; i < n; ++i) {
    if (!std::isfinite(norm.input_offset(i))) {
      throw std::invalid_argument("MlpNormalization.input_offset[" + std::to_string(i) + "] = " +
                                  internal::Num(norm.input_offset(i)) + ": must be finite");
    }
    if (!std::isfinite(norm.input_scale(i)) || norm.input_scale(i) == 0.0) {
      throw std::invalid_argument("MlpNormalization.input_scale[" + std::to_string(i) + "] = " +
                                  internal::Num(norm.input_scale(i)) + ": must be finite and != 0");
    }
  }
  if (!std::isfinite(norm.output_offset)) {
    throw std::invalid_argument("MlpNormalization.output_offset = " +
                                internal::Num(norm.output_offset) + ": must be finite");
  }
  if (!std::isfinite(norm.output_scale) || norm.output_scale == 0.0) {
    throw std::invalid_argument("MlpNormalization.output_scale = " +
                                internal::Num(norm.output_scale) + ": must be finite and != 0");
  }
  normalization_ = std::move(norm);
}

void Mlp::Forward(const Eigen::Ref<const Eigen::MatrixXd>& X, MlpWorkspace* ws) const {
  const Eigen::Index n = X.cols();
  const int L = num_layers();
  std::vector<Eigen::MatrixXd>& act = ws->activations_;
  act[0].leftCols(n) = (X.array().colwise() - normalization_.input_offset.array()).colwise() /
                       normalization_.input_scale.array();
  for (int l = 0; l < L; ++l) {
    const std::size_t k = static_cast<std::size_t>(l);
    auto out = act[k + 1].leftCols(n);
    // lazyProduct: a coefficient-based product. It never allocates and never runs Eigen's
    // (OpenMP-parallel, blocking-dependent) GEMM; the inner dimension is a layer width.
    out.noalias() = W(l).lazyProduct(act[k].leftCols(n));
    out.colwise() += b(l);
    if (l + 1 < L) out = out.array().tanh();
  }
}

void Mlp::EvaluateNormalized(const Eigen::Ref<const Eigen::MatrixXd>& X,
                             Eigen::Ref<Eigen::VectorXd> y_norm, MlpWorkspace* ws) const {
  PF_CHECK(ws != nullptr);
  PF_CHECK(X.rows() == inputs());
  PF_CHECK(y_norm.size() == X.cols());
  ws->Prepare(*this, X.cols(), /*with_deltas=*/false);
  Forward(X, ws);
  y_norm = ws->activations_.back().row(0).head(X.cols()).transpose();
}

void Mlp::Evaluate(const Eigen::Ref<const Eigen::MatrixXd>& X, Eigen::Ref<Eigen::VectorXd> y,
                   MlpWorkspace* ws) const {
  EvaluateNormalized(X, y, ws);
  y = (normalization_.output_offset + normalization_.output_scale * y.array()).matrix();
}

double Mlp::Evaluate(const Eigen::Ref<const Eigen::VectorXd>& x, MlpWorkspace* ws) const {
  MlpWorkspace local;
  double y = 0.0;
  Evaluate(Eigen::Map<const Eigen::MatrixXd>(x.data(), x.size(), 1),
           Eigen::Map<Eigen::VectorXd>(&y, 1), ws != nullptr ? ws : &local);
  return y;
}

void Mlp::EvaluateJacobian(const Eigen::Ref<const Eigen::MatrixXd>& X,
                           Eigen::Ref<Eigen::VectorXd> y_norm, Eigen::Ref<Eigen::MatrixXd> J,
                           MlpWorkspace* ws) const {
  PF_CHECK(ws != nullptr);
  PF_CHECK(X.rows() == inputs());
  PF_CHECK(y_norm.size() == X.cols());
  PF_CHECK(J.rows() == X.cols() && J.cols() == num_params());
  const Eigen::Index n = X.cols();
  const int L = num_layers();
  ws->Prepare(*this, n, /*with_deltas=*/true);
  Forward(X, ws);
  const std::vector<Eigen::MatrixXd>& act = ws->activations_;
  std::vector<Eigen::MatrixXd>& delta = ws->deltas_;
  y_norm = act.back().row(0).head(n).transpose();

  // Last layer (out = 1): d y_norm / d z_{L-1} = 1, so the W entries' columns are a_{L-1}.
  {
    const std::size_t k = static_cast<std::size_t>(L - 1);
    const Eigen::Index in = layer_sizes_[k];
    const Eigen::Index off = offsets_[k];
    for (Eigen::Index j = 0; j < in; ++j) J.col(off + j) = act[k].row(j).head(n).transpose();
    J.col(off + in).setOnes();
  }
  // Hidden layers, backwards: delta_k = d y_norm / d z_{k-1}
  //   = (W(k)^T delta_{k+1}) .* (1 - a_k.^2), with delta_L = 1.
  for (int l = L - 2; l >= 0; --l) {
    const std::size_t k = static_cast<std::size_t>(l) + 1;  // buffer index of a_k = tanh(z_l)
    auto d = delta[k].leftCols(n);
    if (l == L - 2) {
      d = W(l + 1).row(0).transpose().replicate(1, n);
    } else {
      d.noalias() = W(l + 1).transpose().lazyProduct(delta[k + 1].leftCols(n));
    }
    d.array() *= 1.0 - act[k].leftCols(n).array().square();

    const Eigen::Index out = layer_sizes_[k];
    const Eigen::Index in = layer_sizes_[k - 1];
    const Eigen::Index off = offsets_[k - 1];
    const auto a_in = act[k - 1].leftCols(n);
    for (Eigen::Index j = 0; j < in; ++j) {
      for (Eigen::Index i = 0; i < out; ++i) {
        J.col(off + i + j * out) = d.row(i).cwiseProduct(a_in.row(j)).transpose();
      }
    }
    for (Eigen::Index i = 0; i < out; ++i) J.col(off + out * in + i) = d.row(i).transpose();
  }
}

Eigen::VectorXd Mlp::InputGradient(const Eigen::Ref<const Eigen::VectorXd>& x) const {
  if (x.size() != inputs()) {
    throw std::invalid_argument("Mlp::InputGradient: x has size " + std::to_string(x.size()) +
                                ", the network has " + std::to_string(inputs()) + " inputs");
  }
  MlpWorkspace ws;
  ws.Prepare(*this, 1, /*with_deltas=*/false);
  Forward(Eigen::Map<const Eigen::MatrixXd>(x.data(), x.size(), 1), &ws);
  const int L = num_layers();
  // g = d y_norm / d a_k, from k = L - 1 down to 0.
  Eigen::VectorXd g = W(L - 1).row(0).transpose();
  for (int k = L - 1; k >= 1; --k) {
    const std::size_t kk = static_cast<std::size_t>(k);
    g.array() *= 1.0 - ws.activations_[kk].col(0).array().square();
    g = W(k - 1).transpose() * g;
  }
  return (normalization_.output_scale * g.array() / normalization_.input_scale.array()).matrix();
}

void Mlp::InitializeNguyenWidrow(std::uint64_t seed) {
  const int L = num_layers();
  for (int l = 0; l < L; ++l) {
    CounterRng rng(seed, kNguyenWidrowStream, static_cast<std::uint64_t>(l));
    Eigen::Map<Eigen::MatrixXd> w = mutable_W(l);
    Eigen::Map<Eigen::VectorXd> bias = mutable_b(l);
    if (l + 1 == L) {  // linear output layer
      for (Eigen::Index j = 0; j < w.cols(); ++j) {
        for (Eigen::Index i = 0; i < w.rows(); ++i) {
          w(i, j) = rng.Uniform(-kOutputInitHalfWidth, kOutputInitHalfWidth);
        }
      }
      for (Eigen::Index i = 0; i < bias.size(); ++i) {
        bias(i) = rng.Uniform(-kOutputInitHalfWidth, kOutputInitHalfWidth);
      }
      continue;
    }
    const Eigen::Index S = w.rows();
    const Eigen::Index R = w.cols();
    const double magnitude = 0.7 * std::pow(static_cast<double>(S), 1.0 / static_cast<double>(R));
    for (Eigen::Index j = 0; j < R; ++j) {
      for (Eigen::Index i = 0; i < S; ++i) w(i, j) = rng.Uniform(-1.0, 1.0);
    }
    for (Eigen::Index i = 0; i < S; ++i) {
      const double norm = w.row(i).norm();
      if (norm > 0.0) {
        w.row(i) /= norm;
      } else {  // probability zero; keep the row a unit vector
        w(i, 0) = 1.0;
      }
    }
    w *= magnitude;
    for (Eigen::Index i = 0; i < S; ++i) {
      if (S == 1) {
        bias(i) = 0.0;
      } else {
        const double spread =
            -1.0 + 2.0 * static_cast<double>(i) / static_cast<double>(S - 1);  // linspace
        const double sign = (w(i, 0) > 0.0) ? 1.0 : ((w(i, 0) < 0.0) ? -1.0 : 0.0);
        bias(i) = magnitude * spread * sign;
      }
    }
    // Net input [-1, 1] -> tanh's active input range [-2, 2] (initnw's conversion x = 2,
    // y = 0). The inputs already lie in [-1, 1], so initnw's input-range conversion is the
    // identity.
    w *= 2.0;
    bias *= 2.0;
  }
}

}  // namespace powerflex
