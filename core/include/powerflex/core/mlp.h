#pragma once
// A small fully connected network (multilayer perceptron): the cost-to-go approximation
// phi_k of the customised ADP, Eq. (36) (DESIGN.md section 3). Inputs are normalised by the
// network itself, hidden layers are tanh, the single output is linear.
//
// All parameters live in one flat vector (the form the Levenberg-Marquardt trainer works on);
// each layer's weight matrix and bias vector are Eigen::Map views into it. Batched calls take
// one sample per column and reuse the buffers of an MlpWorkspace, so repeated evaluation does
// not allocate.

#include <Eigen/Core>
#include <cstdint>
#include <vector>

namespace powerflex {

class Mlp;

/// The affine maps around the raw network: with x in physical units,
///   y = output_offset + output_scale * net((x - input_offset) ./ input_scale).
/// `net` is the raw network, whose output is the "normalised output" y_norm.
/// The default (empty input vectors) means identity: offset 0 and scale 1 for every input.
struct MlpNormalization {
  Eigen::VectorXd input_offset;  ///< physical units of each input; empty or size inputs
  Eigen::VectorXd input_scale;   ///< physical units per normalised unit; empty or size inputs,
                                 ///< every entry finite and != 0
  double output_offset = 0.0;    ///< physical output units, finite
  double output_scale = 1.0;     ///< physical output units per normalised unit, finite, != 0
};

/// Input offset/scale that map [min, max] of each row of X (one sample per column) to [-1, 1],
/// and output offset/scale that give y zero mean and unit (population) standard deviation.
/// Guards: a row of X with max == min gets scale 1 (offset = the value), and y with zero
/// standard deviation gets scale 1. Throws std::invalid_argument if X has no columns, if
/// y.size() != X.cols() or if any value is not finite.
MlpNormalization NormalizationFromData(const Eigen::Ref<const Eigen::MatrixXd>& X,
                                       const Eigen::Ref<const Eigen::VectorXd>& y);

/// Input offset/scale that map the box [lo, hi] to [-1, 1] (offset = (lo + hi) / 2,
/// scale = (hi - lo) / 2), and the output map of NormalizationFromData from y. Guards: an
/// input with hi == lo gets scale 1, y with zero standard deviation gets scale 1. Throws
/// std::invalid_argument if lo and hi differ in size, hi < lo anywhere, y is empty or any
/// value is not finite.
MlpNormalization NormalizationFromBounds(const Eigen::Ref<const Eigen::VectorXd>& lo,
                                         const Eigen::Ref<const Eigen::VectorXd>& hi,
                                         const Eigen::Ref<const Eigen::VectorXd>& y);

/// Scratch buffers of the batched Mlp calls (per-layer activations and backpropagated
/// sensitivities). Buffers only grow: once a workspace has served a call with n samples,
/// further calls on a network of the same shape with at most n samples do not allocate.
/// One workspace per thread; a workspace may be shared by networks of the same shape.
class MlpWorkspace {
 public:
  MlpWorkspace() = default;

  /// Pre-sizes the buffers for `net` and up to `max_samples` samples (also for
  /// EvaluateJacobian), so that even the first call does not allocate.
  MlpWorkspace(const Mlp& net, Eigen::Index max_samples);

 private:
  friend class Mlp;

  // Makes activations_ (and deltas_ when `with_deltas`) fit `net` and n samples. Allocates
  // only when a buffer is too small or has the wrong number of rows.
  void Prepare(const Mlp& net, Eigen::Index n, bool with_deltas);

  // With L = num_layers() and a_k the input of layer k: activations_[0] = a_0, the
  // normalised input; activations_[k] = a_k = tanh(z_{k-1}) for 1 <= k < L;
  // activations_[L] = z_{L-1} = y_norm (1 x n). Each has rows layer_sizes()[k], >= n cols.
  std::vector<Eigen::MatrixXd> activations_;
  // deltas_[k], 1 <= k < L: d y_norm / d z_{k-1} (same shape as activations_[k]);
  // deltas_[0] is unused and empty.
  std::vector<Eigen::MatrixXd> deltas_;
};

/// A fully connected network with `inputs` inputs, tanh hidden layers of the given widths and
/// one linear output (layer sizes {inputs, h_1, ..., h_H, 1}; H = 0 gives an affine model).
/// Layer l = 0 .. num_layers() - 1 maps layer_sizes()[l] values to layer_sizes()[l + 1]:
///   z_l = W(l) a_l + b(l);  a_{l+1} = tanh(z_l) for hidden layers, y_norm = z_{L-1} for the
/// last layer, with a_0 the normalised input (see MlpNormalization).
///
/// Parameter layout of params() (the flat vector): for each layer l in order, W(l) with
/// rows = out (layer_sizes()[l + 1]), cols = in (layer_sizes()[l]) in column-major order
/// (entry (i, j) at offset_l + i + j * out), then b(l) (entry i at offset_l + out * in + i).
/// num_params() = sum over l of out * (in + 1).
///
/// A new network has all parameters zero and identity normalisation; call
/// InitializeNguyenWidrow() or set params.
class Mlp {
 public:
  /// The RNG stream id of InitializeNguyenWidrow ("NWinit" in ASCII); draws for layer l use
  /// CounterRng(seed, kNguyenWidrowStream, l).
  static constexpr std::uint64_t kNguyenWidrowStream = 0x4e57696e6974ULL;
  /// The output layer is initialised uniform in [-kOutputInitHalfWidth, kOutputInitHalfWidth].
  static constexpr double kOutputInitHalfWidth = 0.1;

  /// `inputs` >= 1, every hidden width >= 1 (0 to 4 hidden layers are what the project uses
  /// and tests; more are allowed). Throws std::invalid_argument naming the bad size.
  Mlp(int inputs, std::vector<int> hidden);

  // Copyable and movable; copies are independent networks.
  Mlp(const Mlp&) = default;
  Mlp& operator=(const Mlp&) = default;
  Mlp(Mlp&&) = default;
  Mlp& operator=(Mlp&&) = default;

  /// Number of inputs.
  int inputs() const { return layer_sizes_.front(); }
  /// Widths of the hidden layers, as given to the constructor.
  std::vector<int> hidden() const;
  /// {inputs, h_1, ..., h_H, 1}.
  const std::vector<int>& layer_sizes() const { return layer_sizes_; }
  /// Number of affine layers, H + 1.
  int num_layers() const { return static_cast<int>(layer_sizes_.size()) - 1; }
  /// Length of params().
  Eigen::Index num_params() const { return params_.size(); }

  /// All parameters, in the layout documented on the class.
  const Eigen::VectorXd& params() const { return params_; }
  /// Writable view of all parameters (fixed size: assign only vectors of num_params()).
  Eigen::Ref<Eigen::VectorXd> mutable_params() { return params_; }
  /// Sets all parameters; throws std::invalid_argument if the size is not num_params().
  void SetParams(const Eigen::Ref<const Eigen::VectorXd>& params);

  /// Offset in params() of W(l); b(l) starts at ParamOffset(l) + out * in.
  Eigen::Index ParamOffset(int l) const;
  /// Weight matrix of layer l (out x in), a view into params(). 0 <= l < num_layers().
  Eigen::Map<const Eigen::MatrixXd> W(int l) const;
  /// Bias of layer l (out), a view into params().
  Eigen::Map<const Eigen::VectorXd> b(int l) const;
  /// Writable views of W(l) and b(l).
  Eigen::Map<Eigen::MatrixXd> mutable_W(int l);
  Eigen::Map<Eigen::VectorXd> mutable_b(int l);

  /// The normalisation applied around the raw network (identity by default). The input
  /// vectors always have size inputs() (empty ones given to the setter are stored as identity).
  const MlpNormalization& normalization() const { return normalization_; }
  /// Sets the normalisation. Empty input vectors mean identity. Throws std::invalid_argument
  /// if an input vector has a size other than 0 or inputs(), or a value is not finite, or a
  /// scale is 0.
  void set_normalization(const MlpNormalization& normalization);

  /// Physical outputs y (size X.cols()) of the samples in the columns of X
  /// (inputs() x n, physical units). Does not allocate once `ws` has served n samples (pass
  /// column-major storage, e.g. MatrixXd or Matrix3Xd, so Eigen::Ref needs no copy).
  /// Size mismatches and a null `ws` are programming errors (PF_CHECK).
  void Evaluate(const Eigen::Ref<const Eigen::MatrixXd>& X, Eigen::Ref<Eigen::VectorXd> y,
                MlpWorkspace* ws) const;

  /// As Evaluate, but the normalised output y_norm = net((x - input_offset) ./ input_scale),
  /// i.e. before output_offset and output_scale. The trainer works in this space.
  void EvaluateNormalized(const Eigen::Ref<const Eigen::MatrixXd>& X,
                          Eigen::Ref<Eigen::VectorXd> y_norm, MlpWorkspace* ws) const;

  /// One sample: the physical output at x (size inputs()). Convenience; it allocates a
  /// workspace on every call unless `ws` is given.
  double Evaluate(const Eigen::Ref<const Eigen::VectorXd>& x, MlpWorkspace* ws = nullptr) const;

  /// Normalised outputs y_norm (size n) and their Jacobian J = d y_norm / d params
  /// (n x num_params(), row s for sample s, columns in the params() layout), by
  /// backpropagation vectorised over the samples. Does not allocate once `ws` has served a
  /// Jacobian call with n samples.
  void EvaluateJacobian(const Eigen::Ref<const Eigen::MatrixXd>& X,
                        Eigen::Ref<Eigen::VectorXd> y_norm, Eigen::Ref<Eigen::MatrixXd> J,
                        MlpWorkspace* ws) const;

  /// dy/dx at x: the gradient of the physical output with respect to the physical input
  /// (size inputs(); units of y per unit of each input). Allocates.
  Eigen::VectorXd InputGradient(const Eigen::Ref<const Eigen::VectorXd>& x) const;

  /// Nguyen-Widrow initialisation, as MATLAB's initnw for tanh layers whose inputs lie in
  /// [-1, 1] (the normalised inputs, or the outputs of a previous tanh layer). For a hidden
  /// layer with S = out units and R = in inputs:
  ///   m = 0.7 * S^(1/R); each row of W = m * (a uniform [-1, 1)^R vector scaled to unit
  ///   length); b_i = m * linspace(-1, 1, S)_i * sign(W(i, 0)) (b = 0 if S == 1); then W and
  ///   b are multiplied by 2, mapping the net input [-1, 1] to tanh's active range [-2, 2].
  /// The output layer (linear, where initnw falls back to random values) is uniform in
  /// [-kOutputInitHalfWidth, kOutputInitHalfWidth], W column-major then b. Deterministic:
  /// layer l draws from CounterRng(seed, kNguyenWidrowStream, l), W in column-major order.
  void InitializeNguyenWidrow(std::uint64_t seed);

 private:
  // Forward pass into ws->activations_ for n = X.cols() samples.
  void Forward(const Eigen::Ref<const Eigen::MatrixXd>& X, MlpWorkspace* ws) const;

  std::vector<int> layer_sizes_;
  std::vector<Eigen::Index> offsets_;  // offsets_[l] = ParamOffset(l)
  Eigen::VectorXd params_;
  MlpNormalization normalization_;
};

}  // namespace powerflex
