#include "core/losses.hpp"

#include <algorithm>

namespace momp {

namespace {

// A fixed number of partial sums (independent of the device), so the bits never depend on it.
constexpr size_t kParts = 256;
constexpr size_t kLocal = 64;  // fixed 1-D group: PoCL compiles once per local size

// Backward work per item (kernels/losses.cl CB, RB): no effect on the bits.
constexpr size_t kColsPerItem = 256, kElemsPerItem = 256;
KernelOptions tunables() {
  return KernelOptions().def("CB", (long)kColsPerItem).def("RB", (long)kElemsPerItem);
}

// Each partial sums a contiguous chunk; the chunking depends on n alone.
size_t chunk_of(size_t n) { return std::max<size_t>(1, (n + kParts - 1) / kParts); }

// Launches loss_final over partials [parts] + counts [parts]; returns grad_scale [1].
Tensor finish(Device& d, const Tensor& partial, const Tensor& count, bool use_count, float d1, float d2,
              float scale, const Tensor& loss) {
  Tensor grad_scale = Tensor::empty(d, {1});
  d.kernel("losses", "loss_final", tunables())
      .launch(1, 1, (unsigned)partial.numel(), partial, count, use_count ? 1 : 0, d1, d2, scale, loss,
              grad_scale);
  return grad_scale;
}

}  // namespace

// ---- cross-entropy ----

CrossEntropySaved cross_entropy_forward(const Tensor& logits, const Tensor& targets,
                                        const CrossEntropyOptions& options, const Tensor& loss) {
  MOMP_REQUIRE(logits.rank() == 2 && logits.dtype() == DType::f32, ShapeError,
               "cross_entropy: logits have shape " << shape_str(logits.shape()) << ", expected [N, V] f32");
  const size_t rows = logits.dim(0), vocab = logits.dim(1);
  MOMP_REQUIRE(vocab >= 1, ShapeError, "cross_entropy: empty vocabulary");
  check_shape("cross_entropy", "targets", targets, {rows});
  MOMP_REQUIRE(targets.dtype() == DType::i32, ShapeError, "cross_entropy: targets must be int32");
  check_shape("cross_entropy", "loss", loss, {1});
  MOMP_REQUIRE(options.label_smoothing >= 0.0f && options.label_smoothing <= 1.0f, ShapeError,
               "cross_entropy: label_smoothing " << options.label_smoothing << " is outside [0, 1]");
  Device& d = logits.device();
  CrossEntropySaved saved;
  saved.lse = Tensor::empty(d, {std::max<size_t>(rows, 1)});
  Tensor row_loss = Tensor::empty(d, {std::max<size_t>(rows, 1)});
  Tensor row_valid = Tensor::empty(d, {std::max<size_t>(rows, 1)}, DType::i32);
  if (rows > 0)
    d.kernel("losses", "ce_rows", tunables())
        .launch(rows, kLocal, (unsigned)rows, (unsigned)vocab, options.ignore_index, options.label_smoothing,
                logits, targets, saved.lse, row_loss, row_valid);
  Tensor partial = Tensor::empty(d, {kParts});
  Tensor count = Tensor::empty(d, {kParts}, DType::i32);
  d.kernel("losses", "masked_partials", tunables())
      .launch(kParts, kLocal, (unsigned)rows, (unsigned)chunk_of(rows), (unsigned)kParts, row_loss, row_valid,
              partial, count);
  saved.grad_scale =
      finish(d, partial, count, options.reduction == CeReduction::mean, 1.0f, 1.0f, options.scale, loss);
  return saved;
}

void cross_entropy_backward(const Tensor& logits, const Tensor& targets, const CrossEntropySaved& saved,
                            const CrossEntropyOptions& options, const Tensor& dloss, float beta,
                            const Tensor& dlogits) {
  check_shape("cross_entropy_backward", "dlogits", dlogits, logits.shape());
  check_shape("cross_entropy_backward", "dloss", dloss, {1});
  const size_t rows = logits.dim(0), vocab = logits.dim(1);
  if (rows == 0) return;
  const size_t blocks = (vocab + kColsPerItem - 1) / kColsPerItem;
  logits.device()
      .kernel("losses", "ce_backward", tunables())
      .launch(Range(blocks, rows), Range(1, kLocal), (unsigned)rows, (unsigned)vocab, options.ignore_index,
              options.label_smoothing, logits, targets, saved.lse, saved.grad_scale, dloss, beta, dlogits);
}

Var cross_entropy(Tape& tape, const Var& logits, const Tensor& targets, const CrossEntropyOptions& options) {
  MOMP_REQUIRE(logits.value().rank() >= 1, ShapeError, "cross_entropy: logits are a scalar");
  const size_t vocab = logits.shape().back(), rows = logits.value().numel() / std::max<size_t>(vocab, 1);
  Shape lead(logits.shape().begin(), logits.shape().end() - 1);
  if (lead.empty()) lead = {1};
  check_shape("cross_entropy", "targets", targets, lead);
  Tensor x = logits.value().view({rows, vocab});
  Tensor t = targets.view({rows});
  Tensor loss = Tensor::empty(tape.device(), {1});
  CrossEntropySaved saved = cross_entropy_forward(x, t, options, loss);
  Var out = make_output(tape, loss, {&logits});
  if (out.requires_grad())
    tape.record([logits, x, t, saved, options, out] {
      float beta;
      Tensor g = logits.grad_target(beta);
      cross_entropy_backward(x, t, saved, options, out.grad(), beta, g.view(x.shape()));
    });
  return out;
}

// ---- masked regression ----

RegKind parse_reg_kind(const std::string& s) {
  if (s == "mse") return RegKind::mse;
  if (s == "l1") return RegKind::l1;
  throw ConfigError("regression loss '" + s + "': expected one of mse, l1");
}
RegMask parse_reg_mask(const std::string& s) {
  if (s == "nonzero") return RegMask::nonzero;
  if (s == "lengths") return RegMask::lengths;
  throw ConfigError("regression loss mask '" + s + "': expected one of nonzero, lengths");
}
RegNorm parse_reg_norm(const std::string& s) {
  if (s == "pt") return RegNorm::pt;
  if (s == "valid_mean") return RegNorm::valid_mean;
  if (s == "sum") return RegNorm::sum;
  if (s == "frame_mean") return RegNorm::frame_mean;
  throw ConfigError("regression loss normalisation '" + s +
                    "': expected one of pt, valid_mean, frame_mean, sum");
}
const char* name_of(RegKind k) { return k == RegKind::mse ? "mse" : "l1"; }
const char* name_of(RegMask m) { return m == RegMask::nonzero ? "nonzero" : "lengths"; }
const char* name_of(RegNorm n) {
  switch (n) {
    case RegNorm::pt:
      return "pt";
    case RegNorm::valid_mean:
      return "valid_mean";
    case RegNorm::frame_mean:
      return "frame_mean";
    default:
      return "sum";
  }
}

namespace {
void check_reg(const char* op, const Tensor& pred, const Tensor& target, const Tensor& lengths,
               const RegLossOptions& options) {
  MOMP_REQUIRE(pred.rank() == 3, ShapeError,
               op << ": pred has shape " << shape_str(pred.shape()) << ", expected [B, T, C]");
  check_shape(op, "target", target, pred.shape());
  if (options.mask == RegMask::lengths) {
    MOMP_REQUIRE(lengths.defined(), ShapeError, op << ": the lengths mask needs a lengths tensor");
    check_shape(op, "lengths", lengths, {pred.dim(0)});
    MOMP_REQUIRE(lengths.dtype() == DType::i32, ShapeError, op << ": lengths must be int32");
  }
}
}  // namespace

RegLossSaved reg_loss_forward(const Tensor& pred, const Tensor& target, const Tensor& lengths,
                              const RegLossOptions& options, const Tensor& loss) {
  check_reg("reg_loss", pred, target, lengths, options);
  check_shape("reg_loss", "loss", loss, {1});
  Device& d = pred.device();
  const size_t B = pred.dim(0), T = pred.dim(1), C = pred.dim(2), n = pred.numel();
  const bool by_len = options.mask == RegMask::lengths;
  Tensor partial = Tensor::empty(d, {kParts});
  Tensor count = Tensor::empty(d, {kParts}, DType::i32);
  d.kernel("losses", "reg_partials", tunables())
      .launch(kParts, kLocal, (unsigned)n, (unsigned)T, (unsigned)std::max<size_t>(C, 1), by_len ? 1 : 0,
              options.kind == RegKind::l1 ? 1 : 0, pred, target, by_len ? lengths : target,
              (unsigned)chunk_of(n), (unsigned)kParts, partial, count);
  float d1 = 1.0f, d2 = 1.0f;
  if (options.normalisation == RegNorm::pt) {
    d1 = (float)n;  // PT's mean over all B*T*C elements ...
    d2 = (float)B;  // ... then the training step's / batch size
  }
  // frame_mean is valid_mean times C: the squared error summed over a frame's values, averaged
  // over the valid frames.
  const bool by_count =
      options.normalisation == RegNorm::valid_mean || options.normalisation == RegNorm::frame_mean;
  const float per_frame = options.normalisation == RegNorm::frame_mean ? (float)C : 1.0f;
  RegLossSaved saved;
  saved.grad_scale = finish(d, partial, count, by_count, d1, d2, options.scale * per_frame, loss);
  return saved;
}

void reg_loss_backward(const Tensor& pred, const Tensor& target, const Tensor& lengths,
                       const RegLossSaved& saved, const RegLossOptions& options, const Tensor& dloss,
                       float beta, const Tensor& dpred) {
  check_reg("reg_loss_backward", pred, target, lengths, options);
  check_shape("reg_loss_backward", "dpred", dpred, pred.shape());
  check_shape("reg_loss_backward", "dloss", dloss, {1});
  const size_t n = pred.numel();
  if (n == 0) return;
  const bool by_len = options.mask == RegMask::lengths;
  pred.device()
      .kernel("losses", "reg_backward", tunables())
      .launch((n + kElemsPerItem - 1) / kElemsPerItem, kLocal, (unsigned)n, (unsigned)pred.dim(1),
              (unsigned)pred.dim(2), by_len ? 1 : 0, options.kind == RegKind::l1 ? 1 : 0, pred, target,
              by_len ? lengths : target, saved.grad_scale, dloss, beta, dpred);
}

Var reg_loss(Tape& tape, const Var& pred, const Tensor& target, const RegLossOptions& options,
             const Tensor& lengths) {
  Tensor loss = Tensor::empty(tape.device(), {1});
  RegLossSaved saved = reg_loss_forward(pred.value(), target, lengths, options, loss);
  Var out = make_output(tape, loss, {&pred});
  if (out.requires_grad())
    tape.record([pred, target, lengths, saved, options, out] {
      float beta;
      Tensor g = pred.grad_target(beta);
      reg_loss_backward(pred.value(), target, lengths, saved, options, out.grad(), beta, g);
    });
  return out;
}

}  // namespace momp
