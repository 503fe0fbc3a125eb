#include "experiments/eval/expert_analysis.hpp"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <sstream>

#include "core/host_rng.hpp"

namespace momp {

namespace {

size_t scored_sequences(const PoseEvalOptions& o, const Split& split) {
  return o.first_n == 0 ? split.sequences.size() : std::min(o.first_n, split.sequences.size());
}

/// Mean of each score's change over the deactivated experts.
std::map<std::string, double> mean_changes(const std::vector<DeactivatedExpert>& experts) {
  std::map<std::string, double> mean;
  for (const DeactivatedExpert& e : experts)
    for (const auto& [name, change] : e.score_changes) mean[name] += change / (double)experts.size();
  return mean;
}

nlohmann::json agreement_json(const LabelAgreement& a) {
  return {{"frames", a.frames},   {"clusters", a.clusters},
          {"classes", a.classes}, {"mutual_information_nats", a.mutual_information},
          {"nmi", a.nmi},         {"purity", a.purity}};
}

}  // namespace

double entropy_nats(const std::vector<double>& counts) {
  double total = 0.0;
  for (double c : counts) {
    MOMP_CHECK(c >= 0.0, "entropy_nats: a negative count " << c);
    total += c;
  }
  MOMP_CHECK(total > 0.0, "entropy_nats: every count is zero");
  double h = 0.0;
  for (double c : counts)
    if (c > 0.0) h -= (c / total) * std::log(c / total);
  return h;
}

LabelAgreement label_agreement(const std::vector<int>& clusters, const std::vector<int>& classes) {
  MOMP_CHECK(clusters.size() == classes.size(), "label_agreement: " << clusters.size()
                                                                    << " cluster labels for "
                                                                    << classes.size() << " classes");
  MOMP_CHECK(!clusters.empty(), "label_agreement: no frames");
  // Contingency table n_ij and its margins, over the labels that occur.
  std::map<std::pair<int, int>, double> joint;
  std::map<int, double> by_cluster, by_class;
  for (size_t i = 0; i < clusters.size(); ++i) {
    joint[{clusters[i], classes[i]}] += 1.0;
    by_cluster[clusters[i]] += 1.0;
    by_class[classes[i]] += 1.0;
  }
  LabelAgreement r;
  const double n = (double)clusters.size();
  r.frames = clusters.size();
  r.clusters = by_cluster.size();
  r.classes = by_class.size();
  // I = sum_ij (n_ij / n) log(n n_ij / (a_i b_j)).
  double mi = 0.0;
  for (const auto& [key, nij] : joint)
    mi += nij / n * std::log(n * nij / (by_cluster[key.first] * by_class[key.second]));
  r.mutual_information = std::max(mi, 0.0);  // rounding can leave -1e-17 for independent labels
  auto values = [](const std::map<int, double>& m) {
    std::vector<double> v;
    for (const auto& kv : m) v.push_back(kv.second);
    return v;
  };
  const double h_cluster = entropy_nats(values(by_cluster)), h_class = entropy_nats(values(by_class));
  // scikit-learn: one label on both sides is a perfect match; otherwise I over the mean entropy
  // (positive then, since one side has two labels at least).
  if (r.clusters == 1 && r.classes == 1)
    r.nmi = 1.0;
  else
    r.nmi = std::min(1.0, r.mutual_information / ((h_cluster + h_class) / 2.0));
  std::map<int, double> best;  // per cluster, the count of its most frequent class
  for (const auto& [key, nij] : joint) best[key.first] = std::max(best[key.first], nij);
  double pure = 0.0;
  for (const auto& kv : best) pure += kv.second;
  r.purity = pure / n;
  return r;
}

size_t mixture_experts(Device& device, Model& model, const MixtureRun& run, const EncodedSplit& enc) {
  MOMP_CHECK(enc.split && enc.size() > 0, "mixture_experts: an empty split");
  DeviceBatch batch = upload_batch(device, enc, {0});
  Tape tape(device);
  tape.set_training(false);
  tape.set_recording(false);
  const Outputs out = model.forward(tape, batch.model, run);
  if (!out.has("alpha")) {
    std::string names;
    for (const std::string& name : out.names()) names += (names.empty() ? "" : ", ") + name;
    throw Error(
        "expert analysis needs a model with a mixture of motion primitives (pose_head type "
        "motion_primitives); model type '" +
        model.type() + "' gives no gating weights \"alpha\" (its outputs: " + names + ")");
  }
  return out.get("alpha").value().dim(2);
}

AlphaFrames record_alpha(Device& device, Model& model, const MixtureRun& run, const EncodedSplit& enc,
                         const PoseEvalOptions& o) {
  MOMP_CHECK(enc.split && o.batch_size >= 1, "record_alpha: no split or batch size 0");
  MOMP_CHECK(o.timing == Timing::gt, "record_alpha: the expert analysis decodes with gt timing");
  const Split& split = *enc.split;
  const size_t n = scored_sequences(o, split);
  MOMP_CHECK(n > 0, "record_alpha: split '" << split.name << "' has no sequence");
  const bool labelled = !split.sequences.front().prim.empty();
  for (size_t i = 0; i < n; ++i) {
    const Sequence& q = split.sequences[i];
    if (labelled != !q.prim.empty() || (labelled && q.prim.size() != q.frames))
      throw DataError(split.prefix + ".prims: sequence " + q.id + " has " + std::to_string(q.prim.size()) +
                      " primitive labels for " + std::to_string(q.frames) + " frames");
  }
  std::unique_ptr<StepModel> inner = model.step_model(run);
  AlphaRecorder recorder(*inner);
  GreedyOptions greedy;
  greedy.timing = Timing::gt;

  AlphaFrames r;
  for (size_t first = 0; first < n; first += o.batch_size) {
    DeviceBatch batch = upload_batch(device, enc, index_range(first, o.batch_size, n));
    greedy_decode(recorder, batch.model, greedy);
    const Tensor& a = recorder.alpha();
    MOMP_CHECK(a.defined(), "expert analysis: the model's decoding step gives no \"alpha\"");
    const size_t L = a.dim(1), K = a.dim(2);
    MOMP_CHECK(r.experts == 0 || r.experts == K, "record_alpha: the mixture changed its K");
    r.experts = K;
    const std::vector<float> alpha = a.to_host();
    for (size_t b = 0; b < batch.indices.size(); ++b) {
      const Sequence& q = split.sequences[batch.indices[b]];
      // Decoder position t (t < N - 1 = trg_lengths[b]) produces frame t + 1.
      for (size_t t = 0; t + 1 < q.frames; ++t) {
        const float* row = alpha.data() + (b * L + t) * K;
        r.alpha.insert(r.alpha.end(), row, row + K);
        if (labelled) r.primitive.push_back(q.prim[t + 1]);
      }
    }
    r.sequences += batch.indices.size();
  }
  return r;
}

std::vector<int> argmax_experts(const AlphaFrames& f) {
  std::vector<int> top(f.frames());
  for (size_t i = 0; i < top.size(); ++i) {
    const float* row = f.alpha.data() + i * f.experts;
    top[i] = (int)(std::max_element(row, row + f.experts) - row);
  }
  return top;
}

ExpertUsage expert_usage(const AlphaFrames& f) {
  MOMP_CHECK(f.frames() > 0, "expert_usage: no frames");
  const size_t K = f.experts;
  ExpertUsage u;
  u.frames = f.frames();
  u.mean_alpha.assign(K, 0.0);
  u.argmax_share.assign(K, 0.0);
  const std::vector<int> top = argmax_experts(f);
  for (size_t i = 0; i < u.frames; ++i) {
    const float* row = f.alpha.data() + i * K;
    for (size_t k = 0; k < K; ++k) u.mean_alpha[k] += row[k];
    u.argmax_share[(size_t)top[i]] += 1.0;
    u.max_alpha_mean += row[top[i]];
  }
  for (size_t k = 0; k < K; ++k) {
    u.mean_alpha[k] /= (double)u.frames;
    u.argmax_share[k] /= (double)u.frames;
  }
  u.max_alpha_mean /= (double)u.frames;
  u.argmax_entropy = entropy_nats(u.argmax_share);
  u.argmax_entropy_normalised = K > 1 ? u.argmax_entropy / std::log((double)K) : 0.0;
  return u;
}

PrimitiveAgreement primitive_agreement(const AlphaFrames& f, uint64_t seed) {
  MOMP_CHECK(f.primitive.size() == f.frames(), "primitive_agreement: the frames carry no primitive labels");
  const std::vector<int> top = argmax_experts(f);
  std::vector<int> experts, primitives;
  for (size_t i = 0; i < top.size(); ++i)
    if (f.primitive[i] >= 0) {
      experts.push_back(top[i]);
      primitives.push_back(f.primitive[i]);
    }
  MOMP_CHECK(!experts.empty(), "primitive_agreement: every frame is rest or transition (label -1)");
  PrimitiveAgreement r;
  r.seed = seed;
  r.actual = label_agreement(experts, primitives);
  HostRng rng(seed);
  shuffle_with(primitives, rng);
  r.shuffled = label_agreement(experts, primitives);
  return r;
}

DeactivationStudy deactivation_study(Device& device, Model& model, const MixtureRun& run, size_t K,
                                     const EncodedSplit& enc, const PoseEvalOptions& options,
                                     const SequenceScorer& scorer) {
  PoseEvalOptions o = options;
  o.keep_outputs = static_cast<bool>(scorer);
  DeactivationStudy s;
  const PoseEvalResult base = evaluate_dtw(device, model, run, enc, o);
  s.dtw = base.dtw;
  s.sequences = base.sequences;
  if (scorer) s.scores = scorer(base.outputs);
  for (size_t k = 0; k < K; ++k) {
    const std::vector<int>& masked = run.masked_experts;
    if (std::find(masked.begin(), masked.end(), (int)k) != masked.end()) continue;
    MixtureRun off = run;
    off.masked_experts.push_back((int)k);
    if (off.masked_experts.size() >= K) continue;  // the mixture needs one active expert
    const PoseEvalResult r = evaluate_dtw(device, model, off, enc, o);
    DeactivatedExpert e;
    e.expert = (int)k;
    e.dtw = r.dtw;
    e.dtw_change = r.dtw - base.dtw;
    if (scorer) {
      e.scores = scorer(r.outputs);
      for (const auto& [name, value] : e.scores) {
        auto it = s.scores.find(name);
        MOMP_CHECK(it != s.scores.end(), "deactivation_study: the scorer gave '"
                                             << name << "' for expert " << k
                                             << " but not for the full mixture");
        e.score_changes[name] = value - it->second;
      }
    }
    s.mean_dtw_change += e.dtw_change;
    s.experts.push_back(std::move(e));
  }
  if (!s.experts.empty()) s.mean_dtw_change /= (double)s.experts.size();
  s.mean_score_changes = mean_changes(s.experts);
  return s;
}

ExpertAnalysis analyse_experts(Device& device, Model& model, const MixtureRun& run, const EncodedSplit& enc,
                               const ExpertAnalysisOptions& options) {
  PoseEvalOptions o = options.eval;
  o.timing = Timing::gt;
  ExpertAnalysis a;
  a.split = enc.split ? enc.split->name : "";
  a.experts = mixture_experts(device, model, run, enc);
  a.frames = record_alpha(device, model, run, enc, o);
  a.usage = expert_usage(a.frames);
  a.has_primitives = !a.frames.primitive.empty();
  if (a.has_primitives) a.agreement = primitive_agreement(a.frames, options.shuffle_seed);
  a.deactivation = deactivation_study(device, model, run, a.experts, enc, o, options.scorer);
  return a;
}

nlohmann::json to_json(const ExpertAnalysis& a) {
  nlohmann::json j;
  j["split"] = a.split;
  j["timing"] = "gt";
  j["experts"] = a.experts;
  j["sequences"] = a.frames.sequences;
  j["frames"] = a.frames.frames();
  j["usage"] = {{"mean_alpha", a.usage.mean_alpha},
                {"argmax_share", a.usage.argmax_share},
                {"max_alpha_mean", a.usage.max_alpha_mean},
                {"argmax_entropy_nats", a.usage.argmax_entropy},
                {"argmax_entropy_normalised", a.usage.argmax_entropy_normalised}};
  if (a.has_primitives) {
    j["agreement"] = {{"nmi_normalisation", "arithmetic mean of the entropies"},
                      {"argmax_expert_vs_primitive", agreement_json(a.agreement.actual)},
                      {"shuffled_labels", agreement_json(a.agreement.shuffled)},
                      {"shuffle_seed", a.agreement.seed}};
  } else {
    j["agreement"] = nullptr;  // no .prims: real data
  }
  nlohmann::json d;
  d["dtw"] = a.deactivation.dtw;
  d["scores"] = a.deactivation.scores;
  d["mean_dtw_change"] = a.deactivation.mean_dtw_change;
  d["mean_score_changes"] = a.deactivation.mean_score_changes;
  d["sequences"] = a.deactivation.sequences;
  d["experts"] = nlohmann::json::array();
  for (const DeactivatedExpert& e : a.deactivation.experts)
    d["experts"].push_back({{"expert", e.expert},
                            {"dtw", e.dtw},
                            {"dtw_change", e.dtw_change},
                            {"scores", e.scores},
                            {"score_changes", e.score_changes}});
  j["deactivation"] = d;
  return j;
}

std::string format_expert_table(const ExpertAnalysis& a) {
  std::ostringstream s;
  char line[256];
  std::snprintf(line, sizeof line, "experts on %s (gt timing): %zu sequences, %zu frames, K = %zu\n",
                a.split.c_str(), a.frames.sequences, a.frames.frames(), a.experts);
  s << line;
  std::snprintf(line, sizeof line, "%-7s %10s %10s %12s\n", "expert", "mean alpha", "argmax", "DTW change");
  s << line;
  for (size_t k = 0; k < a.experts; ++k) {
    std::string change = "masked";
    for (const DeactivatedExpert& e : a.deactivation.experts)
      if (e.expert == (int)k) {
        char c[32];
        std::snprintf(c, sizeof c, "%+.4f", e.dtw_change);
        change = c;
      }
    std::snprintf(line, sizeof line, "%-7zu %10.4f %10.4f %12s\n", k, a.usage.mean_alpha[k],
                  a.usage.argmax_share[k], change.c_str());
    s << line;
  }
  std::snprintf(
      line, sizeof line,
      "mean max alpha %.4f, argmax entropy %.4f nats (%.3f of log K); DTW-MJE %.4f, mean change %+.4f\n",
      a.usage.max_alpha_mean, a.usage.argmax_entropy, a.usage.argmax_entropy_normalised, a.deactivation.dtw,
      a.deactivation.mean_dtw_change);
  s << line;
  if (a.has_primitives) {
    const LabelAgreement &x = a.agreement.actual, &c = a.agreement.shuffled;
    std::snprintf(
        line, sizeof line,
        "argmax expert vs primitive (%zu labelled frames, %zu primitives): NMI %.4f (shuffled %.4f), "
        "purity %.4f (shuffled %.4f)\n",
        x.frames, x.classes, x.nmi, c.nmi, x.purity, c.purity);
    s << line;
  } else {
    s << "no primitive labels (.prims) in this split: no agreement figures\n";
  }
  return s.str();
}

}  // namespace momp
