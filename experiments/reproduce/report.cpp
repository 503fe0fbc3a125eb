#include "experiments/reproduce/report.hpp"

#include <algorithm>
#include <cmath>
#include <map>
#include <set>
#include <sstream>

#include "core/error.hpp"

namespace momp::reproduce {

using nlohmann::json;

namespace {

const double kNaN = std::nan("");

/// Mean and sample standard deviation of the values that exist (NaN: missing).
struct Stat {
  double mean = kNaN, sd = kNaN;
  size_t n = 0;
  bool ok() const { return n > 0; }
};

Stat stat(const std::vector<double>& values) {
  Stat s;
  double sum = 0;
  for (double v : values)
    if (!std::isnan(v)) sum += v, ++s.n;
  if (s.n == 0) return s;
  s.mean = sum / double(s.n);
  if (s.n > 1) {
    double ss = 0;
    for (double v : values)
      if (!std::isnan(v)) ss += (v - s.mean) * (v - s.mean);
    s.sd = std::sqrt(ss / double(s.n - 1));
  }
  return s;
}

std::string fixed(double v, int digits = 2) {
  if (std::isnan(v)) return "-";
  std::ostringstream o;
  o.setf(std::ios::fixed);
  o.precision(digits);
  o << v;
  return o.str();
}

std::string cell(const Stat& s, int digits = 2) {
  if (!s.ok()) return "-";
  return s.n > 1 ? fixed(s.mean, digits) + " ± " + fixed(s.sd, digits) : fixed(s.mean, digits);
}

double at(const json& j, const std::string& pointer) {
  const json::json_pointer p(pointer);
  return j.contains(p) && j.at(p).is_number() ? j.at(p).get<double>() : kNaN;
}

/// The results of one row on one corpus: one JSON per seed that has finished.
struct RowResults {
  std::vector<json> runs;
  int planned = 0;
  Stat of(const std::string& pointer) const {
    std::vector<double> v;
    for (const json& r : runs) v.push_back(at(r, pointer));
    return stat(v);
  }
  bool complete() const { return planned > 0 && int(runs.size()) == planned; }
};

RowResults row_results(const Reproducer& rep, const std::string& config, const std::string& corpus) {
  RowResults rr;
  rr.planned = row_seeds(config, rep.recipe(), corpus == kControlCorpus, rep.options().seeds);
  for (int s = 0; s < rr.planned; ++s)
    if (auto r = rep.result({config, corpus, s, false})) rr.runs.push_back(*r);
  return rr;
}

/// Commits, devices and seeds of the results a table was made from.
struct Provenance {
  std::set<std::string> commits, devices, configs;
  size_t found = 0, planned = 0;
  void add(const RowResults& rr, const std::string& config) {
    configs.insert(config);
    planned += size_t(rr.planned);
    found += rr.runs.size();
    for (const json& r : rr.runs) {
      commits.insert(r.value("commit", "unknown"));
      const std::string device = r.value("device", "unknown");
      devices.insert(device.substr(0, device.find(" | ")));
    }
  }
};

std::string joined(const std::set<std::string>& items) {
  std::string s;
  for (const auto& i : items) s += (s.empty() ? "" : ", ") + i;
  return s.empty() ? "none yet" : s;
}

std::string signature(const Reproducer& rep, const Provenance& p, bool control) {
  std::set<std::string> configs = p.configs;
  configs.insert(kEvaluatorConfig);
  configs.insert("synth_phoenix");
  if (control) configs.insert("synth_phoenix_unique");
  std::string hashes;
  for (const auto& c : configs)
    hashes += (hashes.empty() ? "" : ", ") + c + "=" +
              file_hash(rep.options().configs_dir + "/" + c + ".yaml").substr(0, 12);
  const ScaleRecipe& r = rep.recipe();
  std::ostringstream o;
  o << "Signature: scale " << r.name << " (recipe v" << r.version << "), " << p.found << " of " << p.planned
    << " runs; seeds: " << (rep.options().seeds > 0 ? rep.options().seeds : r.main_seeds)
    << " for the rows of Tables 2, 4, 5, " << (rep.options().seeds > 0 ? rep.options().seeds : r.sweep_seeds)
    << " for the sweeps and the control corpus; commits: " << joined(p.commits)
    << "; devices: " << joined(p.devices) << "; configs: " << hashes << ".\n";
  return o.str();
}

/// A table's Markdown rows and columns.
struct Grid {
  std::vector<std::string> header;
  std::vector<std::vector<std::string>> rows;
  std::string str() const {
    std::string s = "|";
    for (const auto& h : header) s += " " + h + " |";
    s += "\n|";
    for (size_t i = 0; i < header.size(); ++i) s += "---|";
    s += "\n";
    for (const auto& r : rows) {
      s += "|";
      for (size_t i = 0; i < header.size(); ++i) s += " " + (i < r.size() ? r[i] : std::string()) + " |";
      s += "\n";
    }
    return s;
  }
};

/// BLEU orders shown: 4 only, or 4, 3, 2, 1 (the paper's order in Tables 4 and 5).
std::vector<int> bleu_orders(const TableSpec& t) {
  return t.all_bleu ? std::vector<int>{4, 3, 2, 1} : std::vector<int>{4};
}

std::string difference(double d) { return (d >= 0 ? "+" : "") + fixed(d); }

/// "a is above b" judged against the seed noise: a tie when |a - b| is within the larger sd.
enum class Verdict { above, below, tie };
Verdict compare(const Stat& a, const Stat& b) {
  double noise = 0;
  if (!std::isnan(a.sd)) noise = std::max(noise, a.sd);
  if (!std::isnan(b.sd)) noise = std::max(noise, b.sd);
  const double d = a.mean - b.mean;
  if (std::fabs(d) <= noise) return Verdict::tie;
  return d > 0 ? Verdict::above : Verdict::below;
}

const char* kDevB4 = "/scores/dev/gt/bt/bleu4";
const char* kTestB4 = "/scores/test/gt/bt/bleu4";

std::string claim(const Reproducer& rep, const TableSpec& t, const std::map<std::string, RowResults>& ours) {
  for (const TableRow& row : t.rows)
    if (!row.config.empty() && !ours.at(row.config).complete())
      return "Claim not judged yet: some of this table's runs have no result (the signature counts them).";
  const Stat ref = ours.at(t.reference_row).of(kDevB4);
  std::ostringstream o;
  if (t.id == "table1") {
    std::string best_label;
    double best = -1;
    for (const TableRow& row : t.rows) {
      const double m = ours.at(row.config).of(kDevB4).mean;
      if (m > best) best = m, best_label = row.label;
    }
    o << "The paper picks K = 8, its best dev BLEU-4 (13.32; the other K lie 0.65 to 0.79 below). Here the "
         "best "
         "dev BLEU-4 is at "
      << best_label << " (" << fixed(best) << "; K = 8: " << fixed(ref.mean) << "), which "
      << (best_label == "K = 8" ? "supports" : "contradicts") << " that choice at this scale.";
    return o.str();
  }
  if (t.id == "table2" || t.id == "table3") {
    std::vector<std::string> support, contradict, ties;
    for (const TableRow& row : t.rows) {
      if (row.config == t.reference_row) continue;
      const Stat s = ours.at(row.config).of(kDevB4);
      const std::string item = row.label + " " + difference(s.mean - ref.mean);
      switch (compare(ref, s)) {
        case Verdict::above:
          support.push_back(item);
          break;
        case Verdict::below:
          contradict.push_back(item);
          break;
        case Verdict::tie:
          ties.push_back(item);
          break;
      }
    }
    auto list = [](const std::vector<std::string>& v) {
      std::string s;
      for (const auto& i : v) s += (s.empty() ? "" : ", ") + i;
      return v.empty() ? std::string("none") : s;
    };
    o << (t.id == "table2" ? "The paper finds every ablation below full MOMP on dev BLEU-4. "
                           : "The paper finds lambda_T = 2 best on dev BLEU-4 and every lambda_T > 0 above "
                             "lambda_T = 0. ")
      << "Here, dev BLEU-4 of each row minus the reference row ("
      << (t.id == "table2" ? "MOMP" : "lambda_T = 2") << ", " << cell(ref)
      << "); supports the claim: " << list(support) << "; contradicts it: " << list(contradict)
      << "; within the seeds' standard deviation: " << list(ties) << ".";
    if (t.id == "table3") {
      const Stat zero = ours.at("momp_t2p_lt0").of(kDevB4);
      int above_zero = 0, positive = 0;
      for (const TableRow& row : t.rows)
        if (row.config != "momp_t2p_lt0")
          ++positive, above_zero += ours.at(row.config).of(kDevB4).mean > zero.mean;
      o << " " << above_zero << " of " << positive << " rows with lambda_T > 0 are above lambda_T = 0.";
    }
    return o.str();
  }
  // Tables 4 and 5: MOMP against our PT and PT + MDN runs.
  const Stat ref_test = ours.at(t.reference_row).of(kTestB4);
  o << "The paper's MOMP is above Progressive Transformers and the MDN baseline on dev and test BLEU-4. Here "
       "MOMP minus each baseline:";
  bool all_above = true, any_below = false;
  double best_baseline_test = -1;
  for (const TableRow& row : t.rows) {
    if (row.config.empty() || row.config == t.reference_row) continue;
    const Stat dev = ours.at(row.config).of(kDevB4), test = ours.at(row.config).of(kTestB4);
    best_baseline_test = std::max(best_baseline_test, test.mean);
    o << " " << row.label << " dev " << difference(ref.mean - dev.mean) << ", test "
      << difference(ref_test.mean - test.mean) << ";";
    for (auto v : {compare(ref, dev), compare(ref_test, test)}) {
      all_above = all_above && v == Verdict::above;
      any_below = any_below || v == Verdict::below;
    }
  }
  o << (all_above   ? " this supports the claim."
        : any_below ? " this contradicts the claim."
                    : " some differences are within the seeds' standard "
                      "deviation, which neither supports nor "
                      "contradicts it.");
  if (t.id == "table5" && best_baseline_test > 0)
    o << " The paper's \"11% over the state of the art\" (test BLEU-4 13.30 against 11.68, +13.9%) is here "
      << difference(100.0 * (ref_test.mean - best_baseline_test) / best_baseline_test)
      << "% against our best baseline.";
  if (t.id == "table5") {
    // The paper's other claim: text to pose beats gloss to pose (test BLEU-4 13.30 against 12.67).
    const RowResults g2p = row_results(rep, "momp_g2p", kCorpus);
    if (g2p.complete()) {
      const Stat g = g2p.of(kTestB4);
      const Verdict v = compare(ref_test, g);
      o << " The paper's text-to-pose MOMP is above its gloss-to-pose one on test BLEU-4 (13.30 against "
           "12.67); "
           "here "
        << cell(ref_test) << " against " << cell(g) << ", which "
        << (v == Verdict::above   ? "supports"
            : v == Verdict::below ? "contradicts"
                                  : "neither supports nor contradicts")
        << " it.";
    }
  }
  return o.str();
}

std::string pose_table(const Reproducer& rep, const TableSpec& t) {
  std::map<std::string, RowResults> ours, control;
  Provenance prov;
  for (const TableRow& row : t.rows) {
    if (row.config.empty() || ours.count(row.config)) continue;
    ours[row.config] = row_results(rep, row.config, kCorpus);
    prov.add(ours[row.config], row.config);
    if (t.control) {
      control[row.config] = row_results(rep, row.config, kControlCorpus);
      prov.add(control[row.config], row.config);
    }
  }
  Grid g;
  g.header = {"row", "run", "seeds"};
  for (const char* split : {"dev", "test"}) {
    for (int n : bleu_orders(t)) g.header.push_back(std::string(split) + " BLEU-" + std::to_string(n));
    g.header.push_back(std::string(split) + " ROUGE-L");
  }
  for (const char* h :
       {"free: dev / test BLEU-4", "dev DTW-MJE", "usage entropy", "sparsity (max alpha)", "NMI (chance)"})
    g.header.push_back(h);
  if (t.control) {
    g.header.push_back("control: dev / test BLEU-4");
    g.header.push_back("control: NMI (chance)");
  }
  // The ceiling: what the evaluator reads from the ground-truth poses.
  {
    std::vector<std::string> r = {"ground truth (the evaluator's ceiling)", "ours", ""};
    const auto ev = rep.evaluator_result(kCorpus);
    for (const char* split : {"dev", "test"}) {
      for (int n : bleu_orders(t))
        r.push_back(ev ? fixed(at(*ev, std::string("/") + split + "/bleu" + std::to_string(n))) : "-");
      r.push_back(ev ? fixed(at(*ev, std::string("/") + split + "/rouge_l")) : "-");
    }
    r.insert(r.end(), 5, "");
    if (t.control) {
      const auto cv = rep.evaluator_result(kControlCorpus);
      r.push_back(cv ? fixed(at(*cv, "/dev/bleu4")) + " / " + fixed(at(*cv, "/test/bleu4")) : "-");
      r.push_back("");
    }
    g.rows.push_back(r);
  }
  for (const TableRow& row : t.rows) {
    if (!row.config.empty()) {
      const RowResults& rr = ours.at(row.config);
      std::vector<std::string> r = {row.label, "ours",
                                    std::to_string(rr.runs.size()) + "/" + std::to_string(rr.planned)};
      for (const char* split : {"dev", "test"}) {
        const std::string base = std::string("/scores/") + split + "/gt/bt/";
        for (int n : bleu_orders(t)) r.push_back(cell(rr.of(base + "bleu" + std::to_string(n))));
        r.push_back(cell(rr.of(base + "rouge_l")));
      }
      r.push_back(cell(rr.of("/scores/dev/free/bt/bleu4")) + " / " +
                  cell(rr.of("/scores/test/free/bt/bleu4")));
      r.push_back(cell(rr.of("/scores/dev/gt/dtw"), 4));
      r.push_back(cell(rr.of("/experts/argmax_entropy_normalised")));
      r.push_back(cell(rr.of("/experts/max_alpha_mean")));
      const Stat nmi = rr.of("/experts/nmi");
      r.push_back(nmi.ok() ? cell(nmi) + " (" + cell(rr.of("/experts/nmi_shuffled")) + ")" : "-");
      if (t.control) {
        const RowResults& cr = control.at(row.config);
        r.push_back(cell(cr.of("/scores/dev/gt/bt/bleu4")) + " / " + cell(cr.of("/scores/test/gt/bt/bleu4")));
        const Stat cn = cr.of("/experts/nmi");
        r.push_back(cn.ok() ? cell(cn) + " (" + cell(cr.of("/experts/nmi_shuffled")) + ")" : "-");
      }
      if (rr.runs.empty())
        for (size_t i = 3; i < r.size(); ++i)
          if (r[i] == "-" || r[i] == "- / -") r[i] = "not run";
      g.rows.push_back(r);
    }
    std::vector<std::string> p = {row.config.empty() ? row.label : "",
                                  row.config.empty() ? "paper (quoted)" : "paper", ""};
    for (const PaperScores* ps : {&row.paper_dev, &row.paper_test}) {
      for (int n : bleu_orders(t)) p.push_back(ps->bleu[n - 1] < 0 ? "" : fixed(ps->bleu[n - 1]));
      p.push_back(fixed(ps->rouge_l));
    }
    g.rows.push_back(p);
  }
  std::ostringstream o;
  o << "### " << t.title << "\n\n"
    << "Back-translation BLEU and ROUGE-L (x 100) of gt-timed decodes (ground-truth counter and length, as "
       "the "
       "Progressive Transformers code evaluates) on "
    << kCorpus << ", mean ± sd over seeds; `free` decodes run on their own counter. "
    << (t.control ? std::string("The control columns are the same rows on ") + kControlCorpus +
                        " (every gloss its own primitives), scored by its own evaluator. "
                  : "")
    << "Scale " << rep.recipe().name << ": " << rep.recipe().summary << ".\n\n"
    << g.str() << "\n"
    << claim(rep, t, ours) << "\n\n"
    << signature(rep, prov, t.control);
  return o.str();
}

std::string deactivation_table(const Reproducer& rep) {
  const RunSpec run{kDeactivationRow, kCorpus, 0, true};
  const auto r = rep.result(run);
  Provenance prov;
  RowResults rr;
  rr.planned = 1;
  if (r) rr.runs.push_back(*r);
  prov.add(rr, kDeactivationRow);
  Grid g;
  g.header = {"expert masked", "dev BLEU-4", "change", "dev ROUGE-L", "dev DTW-MJE", "DTW change"};
  std::ostringstream o;
  o << "### Primitive deactivation (the paper's text: mean drop 0.83 BLEU-4)\n\n"
    << "Each expert of " << kDeactivationRow
    << " (text to pose, seed 0) masked in turn (its gating logit set to -inf on every frame), gt-timed "
       "decodes of "
       "dev on "
    << kCorpus << ". Scale " << rep.recipe().name << ": " << rep.recipe().summary << ".\n\n";
  if (!r) {
    o << "Not run yet.\n\n" << signature(rep, prov, false);
    return o.str();
  }
  const json& d = (*r)["deactivation"];
  g.rows.push_back({"none", fixed(at(d, "/scores/bleu4")), "", fixed(at(d, "/scores/rouge_l")),
                    fixed(at(d, "/dtw"), 4), ""});
  // A removal counts as a drop or a rise beyond kFlat BLEU-4 (one seed: no spread to test
  // against), and the claim that every primitive contributes needs a drop from each.
  constexpr double kFlat = 0.10;
  int drops = 0, rises = 0, n = 0, largest = -1;
  double summed_drops = 0, largest_drop = 0;
  for (const json& e : d.at("experts")) {
    const double change = at(e, "/score_changes/bleu4");
    drops += change < -kFlat;
    rises += change > kFlat;
    if (change < 0) summed_drops -= change;
    if (change < largest_drop) {
      largest_drop = change;
      largest = e.at("expert").get<int>();
    }
    ++n;
    g.rows.push_back({std::to_string(e.at("expert").get<int>()), fixed(at(e, "/scores/bleu4")),
                      difference(change), fixed(at(e, "/scores/rouge_l")), fixed(at(e, "/dtw"), 4),
                      difference(at(e, "/dtw_change"))});
  }
  const double mean_change = at(d, "/mean_score_changes/bleu4");
  o << g.str() << "\n"
    << "The paper reports that removing one primitive lowers BLEU-4 by 0.83 on average. Here the mean change "
       "is "
    << difference(mean_change) << ", which " << (mean_change < 0 ? "supports" : "contradicts")
    << " a mean drop. Of the " << n << " removals, " << drops << (drops == 1 ? " lowers" : " lower")
    << " BLEU-4 by more than " << fixed(kFlat) << ", " << rises << (rises == 1 ? " raises" : " raise")
    << " it by more than " << fixed(kFlat) << " and " << n - drops - rises
    << (n - drops - rises == 1 ? " moves" : " move") << " it less";
  if (largest >= 0 && summed_drops > 0)
    o << "; expert " << largest << "'s " << difference(largest_drop) << " is "
      << (int)std::lround(100.0 * -largest_drop / summed_drops) << "% of all the drops";
  o << ". That " << (drops == n ? "supports" : "contradicts") << " the claim that every primitive contributes"
    << (drops == n ? "" : ": " + std::to_string(n - drops) + " of them change little or help when removed")
    << ".\n\n"
    << signature(rep, prov, false);
  return o.str();
}

}  // namespace

std::string table_markdown(const Reproducer& reproducer, const std::string& id) {
  if (id == "deactivation") return deactivation_table(reproducer);
  return pose_table(reproducer, table(id));
}

std::string splice_readme(const std::string& readme, const std::string& scale, const std::string& tables) {
  const std::string begin = "<!-- momp reproduce " + scale + ": begin -->";
  const std::string end = "<!-- momp reproduce " + scale + ": end -->";
  const size_t b = readme.find(begin), e = readme.find(end);
  if (b == std::string::npos || e == std::string::npos || e < b)
    throw Error("the README has no '" + begin + "' ... '" + end + "' markers to write the tables between");
  return readme.substr(0, b + begin.size()) + "\n" + tables + readme.substr(e);
}

std::vector<std::pair<std::string, std::string>> signature_hashes(const std::string& markdown) {
  std::vector<std::pair<std::string, std::string>> out;
  std::istringstream in(markdown);
  for (std::string line; std::getline(in, line);) {
    if (line.rfind("Signature:", 0) != 0) continue;
    const size_t c = line.find("configs: ");
    if (c == std::string::npos) continue;
    std::string list = line.substr(c + 9);
    if (!list.empty() && list.back() == '.') list.pop_back();
    std::istringstream items(list);
    for (std::string item; std::getline(items, item, ',');) {
      item.erase(0, item.find_first_not_of(' '));
      const size_t eq = item.find('=');
      if (eq != std::string::npos) out.emplace_back(item.substr(0, eq), item.substr(eq + 1));
    }
  }
  return out;
}

}  // namespace momp::reproduce
