#include "experiments/train/trainer.hpp"

#include <unistd.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <csignal>
#include <filesystem>
#include <fstream>
#include <functional>
#include <limits>
#include <map>
#include <sstream>

#include <nlohmann/json.hpp>
#include <yaml-cpp/yaml.h>

#include "core/ag_ops.hpp"
#include "core/atomic_output.hpp"
#include "core/basic_ops.hpp"
#include "core/checkpoint.hpp"
#include "core/optim.hpp"
#include "experiments/data/data_config.hpp"
#include "experiments/train/batches.hpp"
#include "experiments/train/objective.hpp"
#include "experiments/train/task.hpp"

namespace momp {

namespace fs = std::filesystem;
using json = nlohmann::json;
using Clock = std::chrono::steady_clock;

int TrainResult::exit_code() const {
  if (stop_reason == "SIGINT") return 128 + SIGINT;
  if (stop_reason == "SIGTERM") return 128 + SIGTERM;
  return 0;
}

namespace {

// ---- signals: SIGINT / SIGTERM ask the loop to save and stop after the current step ----

volatile std::sig_atomic_t g_signal = 0;
extern "C" void on_stop_signal(int sig) {
  if (g_signal != 0) {  // a second signal: stop now, without the checkpoint
    std::signal(sig, SIG_DFL);
    std::raise(sig);
    return;
  }
  g_signal = sig;
  const char msg[] = "\nmomp train: stopping after this step with a checkpoint (again to quit at once)\n";
  (void)!write(STDERR_FILENO, msg, sizeof msg - 1);
}

struct SignalScope {
  struct sigaction old_int {
  }, old_term{};
  SignalScope() {
    g_signal = 0;
    struct sigaction sa {};
    sa.sa_handler = on_stop_signal;
    sigemptyset(&sa.sa_mask);
    sigaction(SIGINT, &sa, &old_int);
    sigaction(SIGTERM, &sa, &old_term);
  }
  ~SignalScope() {
    sigaction(SIGINT, &old_int, nullptr);
    sigaction(SIGTERM, &old_term, nullptr);
  }
};

// ---- fault injection for the tests (docs/training.md, Fault injection) ----

/// MOMP_FAULT_NAN=<term>:<step>: that term is multiplied by NaN at that step.
struct NanFault {
  std::string term;
  uint64_t step = 0;
  bool on = false;
};
NanFault nan_fault() {
  NanFault f;
  const char* v = std::getenv("MOMP_FAULT_NAN");
  if (!v) return f;
  std::string s = v;
  const size_t colon = s.rfind(':');
  MOMP_REQUIRE(colon != std::string::npos, ConfigError,
               "MOMP_FAULT_NAN: expected <term>:<step>, got '" << s << "'");
  f.term = s.substr(0, colon);
  f.step = std::stoull(s.substr(colon + 1));
  f.on = true;
  return f;
}
/// MOMP_FAULT_SIGNAL_AT=<step>: the process raises SIGINT after that step (as a user's Ctrl-C).
uint64_t signal_fault_step() {
  const char* v = std::getenv("MOMP_FAULT_SIGNAL_AT");
  return v ? std::stoull(v) : 0;
}

std::string fixed(double v, int digits) {
  std::ostringstream s;
  s.setf(std::ios::fixed);
  s.precision(digits);
  s << v;
  return s.str();
}

std::string short_number(double v) {
  std::ostringstream s;
  s.precision(4);
  s << v;
  return s.str();
}

std::string duration_text(double seconds) {
  if (!(seconds >= 0) || seconds > 1e7) return "?";
  const long s = (long)seconds;
  std::ostringstream o;
  if (s >= 3600)
    o << s / 3600 << "h" << (s % 3600) / 60 << "m";
  else if (s >= 60)
    o << s / 60 << "m" << s % 60 << "s";
  else
    o << s << "s";
  return o.str();
}

/// Every scalar key of a YAML tree as a.b.c = value lines (the log's record of the run).
void flatten(const YAML::Node& node, const std::string& prefix, std::vector<std::string>& out) {
  if (node.IsMap()) {
    for (const auto& kv : node)
      flatten(kv.second,
              prefix.empty() ? kv.first.as<std::string>() : prefix + "." + kv.first.as<std::string>(), out);
  } else if (node.IsSequence()) {
    YAML::Emitter e;
    e << YAML::Flow << node;
    out.push_back(prefix + " = " + e.c_str());
  } else {
    out.push_back(prefix + " = " + (node.IsNull() ? std::string("null") : node.as<std::string>()));
  }
}

json finite_or_null(double v) { return std::isfinite(v) ? json(v) : json(nullptr); }

std::string ckpt_name(uint64_t step) { return std::to_string(step) + ".ckpt"; }

}  // namespace

// ---------------------------------------------------------------------------------------------

struct Trainer::State {
  Device& device;
  TrainOptions options;
  ConfigNode root;
  TrainingConfig cfg;
  DataConfig data;
  std::unique_ptr<TrainTask> task;
  std::unique_ptr<Adam> adam;
  std::unique_ptr<NonFiniteFlag> nonfinite;
  std::unique_ptr<Stage> stage;
  std::unique_ptr<TrainBatches> batches;
  std::unique_ptr<RunDir> run_dir;
  std::string config_text;

  // Resumable state (the checkpoint's metadata and the task's tensors). The metrics are kept
  // oriented, lower is better (a BLEU-4 is stored negated; saved and reported as it is).
  uint64_t step = 0;  ///< steps done
  double best_metric = std::numeric_limits<double>::infinity();
  uint64_t best_step = 0;
  double plateau_best = std::numeric_limits<double>::infinity();
  int plateau_bad = 0;
  std::vector<std::string> validation_lines;
  std::vector<uint64_t> kept_ckpts;

  // Logging window.
  std::vector<std::string> term_names;
  Tensor term_sums;  ///< [n terms] summed over the window's steps
  std::vector<uint64_t> term_counts;
  uint64_t window_steps = 0, window_frames = 0;
  Clock::time_point window_start;
  double window_excluded = 0.0;  ///< seconds of the window spent validating, not training
  double train_seconds = 0.0;
  uint64_t train_steps_timed = 0;
  std::map<std::string, double> last_window_terms;
  NanFault fault;

  uint64_t cached_epoch = std::numeric_limits<uint64_t>::max();
  std::vector<std::vector<size_t>> epoch_batches;

  State(Device& d, const ConfigNode& r, const TrainOptions& o) : device(d), options(o), root(r) {}
  void say(const std::string& line) const {
    if (options.log) std::fprintf(options.log, "%s\n", line.c_str()), std::fflush(options.log);
  }
  std::vector<const ParamGroup*> const_groups() const {
    std::vector<const ParamGroup*> out;
    for (const auto& g : task->groups().all()) out.push_back(g.get());
    return out;
  }
  /// The metric as reported from the oriented one, and back (the same map both ways).
  double oriented(double metric) const { return task->lower_is_better() ? metric : -metric; }
};

Trainer::Trainer(Device& device, const ConfigNode& root, const TrainOptions& options)
    : s_(std::make_unique<State>(device, root, options)) {
  State& s = *s_;
  s.cfg = TrainingConfig::from_config(root);
  s.data = DataConfig::from_config(root);
  s.fault = nan_fault();

  // The run directory is locked and checked first, so a refused directory costs no data
  // loading, but created or emptied only once the model is built (open() below), so a refused
  // model leaves it as it was.
  const bool overwrite = options.overwrite || s.cfg.overwrite;
  s.run_dir = std::make_unique<RunDir>(s.cfg.model_dir, overwrite && !options.resume, "run");
  const bool has_latest = fs::exists(s.run_dir->file("latest.ckpt"));
  if (options.resume && !has_latest)
    throw Error(s.cfg.model_dir + ": --resume, but the run directory has no latest.ckpt to resume from");
  if (!options.resume && s.run_dir->reopened() && has_latest)
    throw OutputError(s.cfg.model_dir +
                      ": holds a training run; pass --resume to continue it or --overwrite to start over");

  // The resolved config: data paths absolute, so the run directory stands on its own.
  s.data.make_absolute();
  YAML::Node resolved = YAML::Clone(root.yaml());
  for (const char* split : {"train", "dev", "test"}) resolved["data"][split] = s.data.prefix(split);
  if (!s.data.src_vocab.empty()) resolved["data"]["src_vocab"] = s.data.src_vocab;
  if (!s.data.gloss_vocab.empty()) resolved["data"]["gloss_vocab"] = s.data.gloss_vocab;
  YAML::Emitter emitter;
  emitter << resolved;
  s.config_text = std::string(emitter.c_str()) + "\n";
  if (options.resume) {
    std::ifstream in(s.run_dir->file("config.yaml"));
    std::stringstream old;
    old << in.rdbuf();
    YAML::Node before = YAML::Load(old.str());
    for (const char* section : {"data", "model"}) {
      YAML::Emitter a, b;
      a << before[section];
      b << resolved[section];
      if (std::string(a.c_str()) != b.c_str())
        throw ConfigError(s.run_dir->file("config.yaml") + ": the run was trained with another '" + section +
                          ":' section; resume with the run's own config (or start a new run)");
    }
  }

  s.task = make_train_task(device, root, s.cfg, s.data);
  ParamGroups& groups = s.task->groups();
  std::vector<std::string> group_names;
  std::string groups_text;
  for (const auto& g : groups.all()) {
    group_names.push_back(g->name());
    groups_text += (groups_text.empty() ? "" : ", ") + g->name();
  }
  const ConfigNode training = root.section("training");
  if (!groups.find(s.cfg.stop_group))
    training.fail("stop_group", "the model has no parameter group '" + s.cfg.stop_group +
                                    "' (its groups: " + groups_text + ")");
  for (const auto& kv : s.cfg.group_learning_rates)
    if (!groups.find(kv.first))
      training.child("group_learning_rates")
          .fail(kv.first,
                "the model has no parameter group '" + kv.first + "' (its groups: " + groups_text + ")");

  s.adam = std::make_unique<Adam>(device, groups.pointers(), s.cfg.adam);
  for (const auto& name : group_names) s.adam->set_lr(name, s.cfg.learning_rate_of(name));
  s.nonfinite = std::make_unique<NonFiniteFlag>(device);
  s.stage = build_stage(s.cfg.stage, {s.cfg.max_steps, s.task->default_run(), group_names});
  s.batches = std::make_unique<TrainBatches>(s.task->train_lengths(), s.cfg.batch_size, s.cfg.random_seed,
                                             s.cfg.shuffle);

  s.run_dir->open();
  if (options.resume) {
    // Everything a step depends on comes back from the checkpoint: parameters, moments,
    // optimizer and schedule state, the noise statistics; the batches and every random draw
    // are functions of (seed, step).
    const std::string latest = s.run_dir->file("latest.ckpt");
    json st = load_checkpoint(latest, groups.pointers(), true);
    s.adam->load_state(optim_state_from_json(st.at("optim")));
    s.step = st.at("step").get<uint64_t>();
    s.best_metric = st.at("best_metric").is_null() ? std::numeric_limits<double>::infinity()
                                                   : s.oriented(st.at("best_metric").get<double>());
    s.best_step = st.at("best_step").get<uint64_t>();
    s.plateau_best = st.at("plateau_best").is_null() ? std::numeric_limits<double>::infinity()
                                                     : s.oriented(st.at("plateau_best").get<double>());
    s.plateau_bad = st.at("plateau_bad").get<int>();
    s.kept_ckpts = st.at("kept_ckpts").get<std::vector<uint64_t>>();
    s.task->restore(SafetensorsFile(latest));
    std::ifstream in(s.run_dir->file("validations.jsonl"));
    for (std::string line; std::getline(in, line);)
      if (!line.empty() && json::parse(line).at("step").get<uint64_t>() <= s.step)
        s.validation_lines.push_back(line);
    s.say("resumed " + latest + " at step " + std::to_string(s.step));
  } else {
    s.run_dir->write_file("config.yaml", s.config_text);
    s.task->write_run_files(*s.run_dir);
  }

  s.say("momp train: " + s.cfg.model_dir + (options.resume ? " (resumed)" : ""));
  s.say("device: " + device.info().summary());
  s.say("data: " + s.task->data_summary());
  std::string groups_line = "parameters:";
  for (const auto& g : groups.all())
    groups_line +=
        " " + g->name() + " " + std::to_string(g->count()) +
        (g->trainable() ? " (lr " + short_number(s.adam->lr(g->name())) + ")" : " (buffers, not trained)");
  s.say(groups_line);
  s.say("stage: " + s.stage->describe());
  // Throughput is measured over whole cycles (F, F, F, G): the logging window is rounded up.
  const uint64_t cycle = s.stage->cycle();
  if (s.cfg.logging_freq % cycle != 0) {
    s.cfg.logging_freq = (s.cfg.logging_freq / cycle + 1) * cycle;
    s.say("logging every " + std::to_string(s.cfg.logging_freq) + " steps (whole " + std::to_string(cycle) +
          "-step cycles)");
  }
  std::vector<std::string> keys;
  flatten(resolved, "", keys);
  for (const auto& k : keys) s.say("  " + k);
}

Trainer::~Trainer() = default;

TrainResult Trainer::run() {
  State& s = *s_;
  Device& d = s.device;
  TrainTask& task = *s.task;
  ParamGroups& groups = task.groups();
  SignalScope signals;
  const uint64_t signal_at = signal_fault_step();
  const uint64_t per_epoch = s.batches->batches_per_epoch();
  const bool tty = s.options.log && isatty(fileno(s.options.log));
  TrainResult result;
  result.run_dir = s.cfg.model_dir;

  // Reads the NaN flag; throws naming the step and the non-finite terms of the window.
  auto check_finite = [&](const std::vector<float>& sums) {
    const NonFiniteFlag::Report rep = s.nonfinite->read();
    if (rep.first_bad_step < 0) return;
    std::string bad;
    for (size_t i = 0; i < s.term_names.size() && i < sums.size(); ++i)
      if (!std::isfinite(sums[i])) bad += (bad.empty() ? "'" : ", '") + s.term_names[i] + "'";
    if (bad.empty())
      bad = "the gradient norm";
    else
      bad = "loss term " + bad;
    const std::string latest = s.run_dir->file("latest.ckpt");
    throw NonFiniteError("step " + std::to_string(rep.first_bad_step) + ": " + bad +
                         " is NaN or Inf; training stopped. The last good checkpoint is kept: " +
                         (fs::exists(latest) ? latest : std::string("(none saved yet)")));
  };
  auto read_window = [&]() {
    std::vector<float> sums = s.term_sums.defined() ? s.term_sums.to_host() : std::vector<float>();
    check_finite(sums);
    return sums;
  };

  auto save = [&](bool numbered_keep) {
    json st;
    st["step"] = s.step;
    st["optim"] = to_json(s.adam->state());
    // JSON has no infinity: before the first validation these are null.
    st["best_metric"] = finite_or_null(s.oriented(s.best_metric));
    st["best_step"] = s.best_step;
    st["plateau_best"] = finite_or_null(s.oriented(s.plateau_best));
    st["plateau_bad"] = s.plateau_bad;
    const StepPlan next = s.stage->plan(s.step);
    st["stage"] = {
        {"type", s.cfg.stage_type}, {"next_phase", next.phase}, {"next_epsilon", next.run.epsilon}};
    st["epoch"] = s.step / per_epoch;
    st["batch_in_epoch"] = s.step % per_epoch;
    st["random_seed"] = s.cfg.random_seed;
    st["config_hash"] = std::to_string(std::hash<std::string>()(s.config_text));
    if (numbered_keep && (s.kept_ckpts.empty() || s.kept_ckpts.back() != s.step))
      s.kept_ckpts.push_back(s.step);
    // Rotation: the newest keep_last_ckpts numbered files stay, and whichever best points at.
    while (s.kept_ckpts.size() > s.cfg.keep_last_ckpts) {
      const uint64_t old = s.kept_ckpts.front();
      s.kept_ckpts.erase(s.kept_ckpts.begin());
      if (old != s.best_step && old != s.step) fs::remove(s.run_dir->file(ckpt_name(old)));
    }
    st["kept_ckpts"] = s.kept_ckpts;
    const std::string path = s.run_dir->file(ckpt_name(s.step));
    save_checkpoint(path, s.const_groups(), st, s.task->checkpoint_tensors());
    update_checkpoint_link(s.run_dir->file("latest.ckpt"), ckpt_name(s.step));
    return path;
  };

  auto validate = [&]() {
    const Clock::time_point validation_start = Clock::now();
    json line;
    line["step"] = s.step;
    line["epoch"] = s.step / per_epoch;
    for (const auto& kv : s.last_window_terms) line["train"][kv.first] = kv.second;
    const TaskValidation v = task.validate(s.cfg.validation_sentences, s.cfg.batch_size);
    line.update(v.line);

    // Per-term gradient norms per module, on the first batch of epoch 0 (docs/training.md,
    // Loss scales): the weighted term alone, every group recording, no dropout.
    if (s.cfg.diagnose_gradients) {
      const std::vector<size_t> first_batch = s.batches->epoch(0).front();
      StepPlan all;
      all.phase = "diagnose";
      all.run = task.default_run();
      std::map<std::string, std::vector<double>> total_grad;  // group -> summed weighted grads
      for (const std::string& name : s.term_names) {
        if (s.cfg.weight_of(name) == 0.0) continue;
        // The objective of this term alone (the others enter with weight 0, see forward_objective).
        StepPlan one = all;
        for (const std::string& other : s.term_names)
          if (other != name) one.skipped_terms.insert(other);
        apply_plan(groups, one);
        s.adam->zero_grad();
        Tape tp(d);
        tp.set_training(false);
        StepForward f;
        task.forward(tp, one.run, first_batch, 0, f);
        weigh_terms(tp, one, s.cfg, f);
        tp.backward(f.total);
        std::map<std::string, double> sq;
        for (const auto& g : groups.all()) {
          std::vector<float> grad = g->grads().to_host();
          auto& acc = total_grad[g->name()];
          acc.resize(grad.size(), 0.0);
          for (size_t i = 0; i < grad.size(); ++i) acc[i] += grad[i];
          for (const auto& p : g->params()) {
            double ss = 0.0;
            for (size_t i = 0; i < shape_numel(p->shape); ++i)
              ss += (double)grad[p->offset + i] * grad[p->offset + i];
            sq[task.module_of(p->name)] += ss;
          }
        }
        for (const auto& kv : sq) line["grad_norm_by_term"][name][kv.first] = std::sqrt(kv.second);
      }
      for (const auto& kv : total_grad) {
        double ss = 0.0;
        for (double v : kv.second) ss += v * v;
        line["grad_norm"][kv.first] = std::sqrt(ss);
      }
      s.adam->zero_grad();
    }

    // Plateau schedule on the metric (PyTorch ReduceLROnPlateau, mode min on the oriented
    // metric, i.e. max for BLEU-4; absolute threshold).
    const double metric = s.oriented(v.metric);
    if (s.cfg.scheduling == "plateau") {
      if (metric < s.plateau_best - s.cfg.plateau_threshold) {
        s.plateau_best = metric;
        s.plateau_bad = 0;
      } else if (++s.plateau_bad > s.cfg.patience) {
        for (const auto& g : groups.all())
          s.adam->set_lr(g->name(), s.adam->lr(g->name()) * s.cfg.decrease_factor);
        s.plateau_bad = 0;
      }
    }
    for (const auto& g : groups.all()) line["learning_rate"][g->name()] = s.adam->lr(g->name());
    const bool best = metric < s.best_metric;
    if (best) {
      s.best_metric = metric;
      s.best_step = s.step;
    }
    line["best"] = best;
    result.last_metric = v.metric;
    const std::string path = save(true);
    if (best) update_checkpoint_link(s.run_dir->file("best.ckpt"), ckpt_name(s.step));
    s.validation_lines.push_back(line.dump());
    std::string all;
    for (const auto& l : s.validation_lines) all += l + "\n";
    s.run_dir->write_file("validations.jsonl", all);
    if (tty) std::fprintf(s.options.log, "\n");
    s.say("validation step " + std::to_string(s.step) + ": " + v.summary + (best ? " (best)" : "") + ", lr " +
          short_number(s.adam->lr(s.cfg.stop_group)) + ", saved " + path);
    // The window times training steps only: a validation inside it is taken out, and the
    // steps before it stay counted (resetting the start here divided them by the time since).
    s.window_excluded += std::chrono::duration<double>(Clock::now() - validation_start).count();
  };

  auto report_window = [&](const std::vector<float>& sums) {
    const double secs = std::max(
        1e-9, std::chrono::duration<double>(Clock::now() - s.window_start).count() - s.window_excluded);
    s.train_seconds += secs;
    s.train_steps_timed += s.window_steps;
    std::ostringstream line;
    line << "step " << s.step << "/" << s.cfg.max_steps << "  " << fixed(s.window_steps / secs, 2)
         << " steps/s  " << (long)(s.window_frames / secs) << " frames/s ";
    s.last_window_terms.clear();
    for (size_t i = 0; i < s.term_names.size(); ++i)
      if (s.term_counts[i] > 0) {
        const double mean = sums[i] / (double)s.term_counts[i];
        s.last_window_terms[s.term_names[i]] = mean;
        line << " " << s.term_names[i] << " " << short_number(mean);
      }
    const NonFiniteFlag::Report rep = s.nonfinite->read();
    line << "  |g| " << short_number(rep.grad_norm) << "  lr " << short_number(s.adam->lr(s.cfg.stop_group));
    const double rate = s.train_steps_timed / std::max(s.train_seconds, 1e-9);
    line << "  eta " << duration_text((double)(s.cfg.max_steps - s.step) / rate);
    if (tty)
      std::fprintf(s.options.log, "\r%s\033[K", line.str().c_str()), std::fflush(s.options.log);
    else
      s.say(line.str());
    s.window_steps = s.window_frames = 0;
    s.window_start = Clock::now();
    s.window_excluded = 0.0;
    if (s.term_sums.defined()) s.term_sums.fill_zero();
    std::fill(s.term_counts.begin(), s.term_counts.end(), 0);
  };

  s.window_start = Clock::now();
  while (true) {
    if (s.step >= s.cfg.max_steps) {
      result.stop_reason = "max_steps";
      break;
    }
    if (s.options.stop_at > 0 && s.step >= s.options.stop_at) {
      result.stop_reason = "stop_at";
      break;
    }
    if (g_signal != 0) {
      result.stop_reason = g_signal == SIGTERM ? "SIGTERM" : "SIGINT";
      break;
    }
    if (s.adam->lr(s.cfg.stop_group) < s.cfg.learning_rate_min) {
      result.stop_reason = "learning_rate_min";
      break;
    }

    // ---- one step ----
    const uint64_t epoch = s.step / per_epoch, index = s.step % per_epoch;
    if (epoch != s.cached_epoch) {
      s.epoch_batches = s.batches->epoch(epoch);
      s.cached_epoch = epoch;
    }
    if (index == 0) task.begin_epoch(epoch, per_epoch);
    const StepPlan plan = s.stage->plan(s.step);
    Tape tape(d);
    size_t frames = 0;
    StepForward f = run_step(
        tape, groups, *s.adam, *s.nonfinite, plan, s.cfg, s.step,
        [&](Tape& t, StepForward& sf) {
          frames = task.forward(t, plan.run, s.epoch_batches[index], epoch, sf);
        },
        [&](Tape& t, StepForward& sf) {
          if (s.term_names.empty()) check_loss_weights(s.cfg, sf.terms);  // before the first update
          if (s.fault.on && s.fault.step == s.step)
            for (auto& term : sf.terms)
              if (term.first == s.fault.term) {
                term.second = scale(t, term.second, std::numeric_limits<float>::quiet_NaN());
                sf.total = add(t, sf.total, term.second);
              }
          task.after_forward(sf.out);
        });
    if (s.term_names.empty()) {
      for (const auto& term : f.terms) s.term_names.push_back(term.first);
      s.term_sums = Tensor::zeros(d, {s.term_names.size()});
      s.term_counts.assign(s.term_names.size(), 0);
    }
    for (size_t i = 0; i < f.terms.size(); ++i)
      if (f.in_objective[i]) {
        Tensor slot(s.term_sums.storage(), s.term_sums.offset() + i, f.terms[i].second.shape(), DType::f32);
        axpby(1.0f, f.terms[i].second.value(), 1.0f, slot);
        ++s.term_counts[i];
      }
    ++s.step;
    ++s.window_steps;
    s.window_frames += frames;
    if (signal_at > 0 && s.step == signal_at) std::raise(SIGINT);

    const bool last = s.step >= s.cfg.max_steps;
    const bool log = s.step % s.cfg.logging_freq == 0 || last,
               val = s.step % s.cfg.validation_freq == 0 || last;
    if (log || val) {
      const std::vector<float> sums = read_window();  // the one read: terms and the NaN flag
      if (log) report_window(sums);
      if (val) validate();
    }
  }

  // A stop between validations keeps its place in a checkpoint (after the NaN check).
  const bool saved = !s.kept_ckpts.empty() && s.kept_ckpts.back() == s.step;
  if (s.step > 0 && !saved && result.stop_reason != "learning_rate_min") {
    read_window();
    const std::string path = save(true);
    s.say("saved " + path + " (" + result.stop_reason + ")");
  }
  result.steps = s.step;
  result.best_metric = s.oriented(s.best_metric);
  result.best_step = s.best_step;
  if (tty) std::fprintf(s.options.log, "\n");
  s.say("stopped at step " + std::to_string(s.step) + " (" + result.stop_reason + "); best dev " +
        (task.lower_is_better() ? "DTW " : "BLEU-4 ") + fixed(result.best_metric, 4) + " at step " +
        std::to_string(s.best_step) + "; run directory " + s.cfg.model_dir);
  return result;
}

}  // namespace momp
