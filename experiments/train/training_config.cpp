#include "experiments/train/training_config.hpp"

#include "experiments/train/stage.hpp"

namespace momp {

namespace {

/// `key: {name: number}`: loss weights (finite, >= 0) or learning rates (finite, > 0).
std::map<std::string, double> number_map(const ConfigNode& parent, const std::string& key, bool positive) {
  std::map<std::string, double> out;
  ConfigNode node = parent.child(key);
  if (!node.defined()) return out;
  if (!node.is_map()) parent.fail(key, "expected a map of name: number");
  for (const std::string& name : node.keys())
    out[name] = positive ? node.get_positive(name, 1.0) : node.get_weight(name, 1.0);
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
  c.adam.lr = t.get_positive("learning_rate", c.adam.lr);
  c.group_learning_rates = number_map(t, "group_learning_rates", true);
  c.learning_rate_min = t.get_weight("learning_rate_min", c.learning_rate_min);
  c.stop_group = t.get<std::string>("stop_group", c.stop_group);
  if (t.has("adam_betas")) {
    std::vector<double> b = t.get<std::vector<double>>("adam_betas", {});
    if (b.size() != 2 || !(b[0] >= 0 && b[0] < 1 && b[1] >= 0 && b[1] < 1))
      t.fail("adam_betas", "expected two numbers in [0, 1), e.g. [0.9, 0.999]");
    c.adam.beta1 = b[0];
    c.adam.beta2 = b[1];
  }
  c.adam.eps = t.get_positive("adam_eps", c.adam.eps);
  c.adam.weight_decay = t.get_weight("weight_decay", c.adam.weight_decay);
  c.adam.clip_norm = t.get_weight("clip_grad_norm", 5.0);  // 0 disables clipping
  c.adam.track_grad_norm = true;                           // logged, and checked for NaN

  c.scheduling = t.get<std::string>("scheduling", c.scheduling);
  if (c.scheduling != "plateau" && c.scheduling != "none")
    t.fail("scheduling", "expected plateau or none, got '" + c.scheduling + "'");
  c.patience = (int)t.get_integer("patience", c.patience, 0, 1000000);
  c.decrease_factor = t.get_number("decrease_factor", c.decrease_factor, 0.0, 1.0);
  if (c.decrease_factor == 0.0 || c.decrease_factor == 1.0)
    t.fail("decrease_factor", "expected a number in (0, 1): the learning rate must fall and stay > 0");
  c.plateau_threshold = t.get_weight("plateau_threshold", c.plateau_threshold);

  if (!t.has("max_steps")) t.fail("max_steps", "required key is missing");
  c.max_steps = (uint64_t)t.get_integer("max_steps", 0, 1, kMaxSteps);
  c.batch_size = t.get_size("batch_size", c.batch_size, 1, 65536);
  c.shuffle = t.get<bool>("shuffle", c.shuffle);
  c.random_seed = (uint64_t)t.get_integer("random_seed", (long long)c.random_seed, 0, INT64_MAX);

  c.validation_freq = (uint64_t)t.get_integer("validation_freq", (long long)c.validation_freq, 1, kMaxSteps);
  c.validation_sentences =
      t.get_size("validation_sentences", c.validation_sentences, 0);  // 0: the whole dev split
  c.eval_metric = t.get<std::string>("eval_metric", c.eval_metric);
  if (c.eval_metric != "dtw" && c.eval_metric != "bleu4")
    t.fail("eval_metric", "expected dtw (pose models) or bleu4 (the back-translation evaluator), got '" +
                              c.eval_metric + "'");
  c.logging_freq = (uint64_t)t.get_integer("logging_freq", (long long)c.logging_freq, 1, kMaxSteps);
  c.diagnose_gradients = t.get<bool>("diagnose_gradients", c.diagnose_gradients);

  c.model_dir = t.require<std::string>("model_dir");
  if (c.model_dir.empty()) t.fail("model_dir", "must name a directory");
  c.keep_last_ckpts = t.get_size("keep_last_ckpts", c.keep_last_ckpts, 1, 1000);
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
