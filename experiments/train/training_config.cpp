#include "experiments/train/training_config.hpp"

namespace momp {

namespace {

std::map<std::string, double> number_map(const ConfigNode& parent, const std::string& key, bool positive) {
  std::map<std::string, double> out;
  ConfigNode node = parent.child(key);
  if (!node.defined()) return out;
  if (!node.is_map()) parent.fail(key, "expected a map of name: number");
  for (const std::string& name : node.keys()) {
    const double v = node.get<double>(name, 0.0);
    if (!(v >= 0.0) || (positive && !(v > 0.0))) node.fail(name, positive ? "must be > 0" : "must be >= 0");
    out[name] = v;
  }
  return out;
}

}  // namespace

TrainingConfig TrainingConfig::from_node(const ConfigNode& t) {
  t.check_keys({"stage",
                "loss_weights",
                "regression",
                "optimizer",
                "learning_rate",
                "group_learning_rates",
                "learning_rate_min",
                "stop_group",
                "adam_betas",
                "adam_eps",
                "weight_decay",
                "clip_grad_norm",
                "scheduling",
                "patience",
                "decrease_factor",
                "plateau_threshold",
                "max_steps",
                "batch_size",
                "shuffle",
                "random_seed",
                "validation_freq",
                "validation_sentences",
                "eval_metric",
                "logging_freq",
                "diagnose_gradients",
                "model_dir",
                "keep_last_ckpts",
                "overwrite"});
  TrainingConfig c;
  c.stage = t.child("stage");
  if (c.stage.defined()) {
    if (!c.stage.is_map()) t.fail("stage", "expected a map with a type (joint, bcd, em)");
    c.stage_type = c.stage.require<std::string>("type");
  }
  c.loss_weights = number_map(t, "loss_weights", false);
  c.loss_weights_node = t.child("loss_weights");

  ConfigNode reg = t.child("regression");
  if (reg.defined()) {
    reg.check_keys({"kind", "mask", "normalisation"});
    auto parse = [&](const std::string& key, auto parser, auto fallback) {
      try {
        return reg.has(key) ? parser(reg.get<std::string>(key, "")) : fallback;
      } catch (const ConfigError& e) {
        reg.fail(key, e.what());
      }
    };
    c.regression.kind = parse("kind", parse_reg_kind, c.regression.kind);
    c.regression.mask = parse("mask", parse_reg_mask, c.regression.mask);
    c.regression.normalisation = parse("normalisation", parse_reg_norm, c.regression.normalisation);
  }

  try {
    c.adam.variant = parse_adam_variant(t.get<std::string>("optimizer", "adam"));
  } catch (const ConfigError& e) {
    t.fail("optimizer", e.what());
  }
  c.adam.lr = t.get<double>("learning_rate", c.adam.lr);
  if (!(c.adam.lr > 0)) t.fail("learning_rate", "must be > 0");
  c.group_learning_rates = number_map(t, "group_learning_rates", true);
  c.learning_rate_min = t.get<double>("learning_rate_min", c.learning_rate_min);
  if (!(c.learning_rate_min >= 0)) t.fail("learning_rate_min", "must be >= 0");
  c.stop_group = t.get<std::string>("stop_group", c.stop_group);
  if (t.has("adam_betas")) {
    std::vector<double> b = t.get<std::vector<double>>("adam_betas", {});
    if (b.size() != 2 || !(b[0] >= 0 && b[0] < 1 && b[1] >= 0 && b[1] < 1))
      t.fail("adam_betas", "expected two numbers in [0, 1), e.g. [0.9, 0.999]");
    c.adam.beta1 = b[0];
    c.adam.beta2 = b[1];
  }
  c.adam.eps = t.get<double>("adam_eps", c.adam.eps);
  if (!(c.adam.eps > 0)) t.fail("adam_eps", "must be > 0");
  c.adam.weight_decay = t.get<double>("weight_decay", c.adam.weight_decay);
  if (!(c.adam.weight_decay >= 0)) t.fail("weight_decay", "must be >= 0");
  c.adam.clip_norm = t.get<double>("clip_grad_norm", 5.0);
  if (!(c.adam.clip_norm >= 0)) t.fail("clip_grad_norm", "must be >= 0 (0 disables clipping)");
  c.adam.track_grad_norm = true;  // logged, and checked for NaN

  c.scheduling = t.get<std::string>("scheduling", c.scheduling);
  if (c.scheduling != "plateau" && c.scheduling != "none")
    t.fail("scheduling", "expected plateau or none, got '" + c.scheduling + "'");
  c.patience = t.get<int>("patience", c.patience);
  if (c.patience < 0) t.fail("patience", "must be >= 0");
  c.decrease_factor = t.get<double>("decrease_factor", c.decrease_factor);
  if (!(c.decrease_factor > 0 && c.decrease_factor < 1)) t.fail("decrease_factor", "must be in (0, 1)");
  c.plateau_threshold = t.get<double>("plateau_threshold", c.plateau_threshold);
  if (!(c.plateau_threshold >= 0)) t.fail("plateau_threshold", "must be >= 0");

  const long max_steps = t.require<long>("max_steps");
  if (max_steps < 1) t.fail("max_steps", "must be >= 1");
  c.max_steps = (uint64_t)max_steps;
  const long batch = t.get<long>("batch_size", (long)c.batch_size);
  if (batch < 1) t.fail("batch_size", "must be >= 1");
  c.batch_size = (size_t)batch;
  c.shuffle = t.get<bool>("shuffle", c.shuffle);
  const long seed = t.get<long>("random_seed", (long)c.random_seed);
  if (seed < 0) t.fail("random_seed", "must be >= 0");
  c.random_seed = (uint64_t)seed;

  const long vf = t.get<long>("validation_freq", (long)c.validation_freq);
  if (vf < 1) t.fail("validation_freq", "must be >= 1");
  c.validation_freq = (uint64_t)vf;
  const long vs = t.get<long>("validation_sentences", (long)c.validation_sentences);
  if (vs < 0) t.fail("validation_sentences", "must be >= 0 (0: the whole dev split)");
  c.validation_sentences = (size_t)vs;
  c.eval_metric = t.get<std::string>("eval_metric", c.eval_metric);
  if (c.eval_metric != "dtw" && c.eval_metric != "bleu4")
    t.fail("eval_metric", "expected dtw (pose models) or bleu4 (the back-translation evaluator), got '" +
                              c.eval_metric + "'");
  const long lf = t.get<long>("logging_freq", (long)c.logging_freq);
  if (lf < 1) t.fail("logging_freq", "must be >= 1");
  c.logging_freq = (uint64_t)lf;
  c.diagnose_gradients = t.get<bool>("diagnose_gradients", c.diagnose_gradients);

  c.model_dir = t.require<std::string>("model_dir");
  if (c.model_dir.empty()) t.fail("model_dir", "must name a directory");
  const long keep = t.get<long>("keep_last_ckpts", (long)c.keep_last_ckpts);
  if (keep < 1) t.fail("keep_last_ckpts", "must be >= 1");
  c.keep_last_ckpts = (size_t)keep;
  c.overwrite = t.get<bool>("overwrite", c.overwrite);
  return c;
}

double TrainingConfig::learning_rate_of(const std::string& name) const {
  auto it = group_learning_rates.find(name);
  return it == group_learning_rates.end() ? adam.lr : it->second;
}

double TrainingConfig::weight_of(const std::string& term) const {
  auto it = loss_weights.find(term);
  return it == loss_weights.end() ? 1.0 : it->second;
}

}  // namespace momp
