// Plots through gnuplot (docs/rendering.md): the blending coefficients per frame (the MOMP
// paper's Figure 4) and a run's training curves. The data and the script go into a scratch
// directory, gnuplot runs on them as a child process (pngcairo terminal, which Debian's
// gnuplot-nox has), and the PNG is put in place whole.
#include <fcntl.h>
#include <spawn.h>
#include <sys/wait.h>

#include <algorithm>
#include <cerrno>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <fstream>
#include <map>
#include <sstream>
#include <vector>

#include <nlohmann/json.hpp>

#include "core/atomic_output.hpp"
#include "core/error.hpp"
#include "experiments/render/draw.hpp"

extern char** environ;

namespace momp::render {

namespace {

/// A gnuplot single-quoted string ('' is its one escape).
std::string quoted(const std::string& s) {
  std::string out = "'";
  for (char c : s) out += c == '\'' ? std::string("''") : std::string(1, c);
  return out + "'";
}

std::string hex(Bgr c) {
  char buf[8];
  std::snprintf(buf, sizeof buf, "#%02x%02x%02x", c.r, c.g, c.b);
  return buf;
}

void write_text(const std::string& path, const std::string& text) {
  std::ofstream out(path, std::ios::binary);
  out << text;
  MOMP_REQUIRE(out.good(), Error, path << ": cannot be written");
}

/// Runs `gnuplot script` (every path in it absolute) and puts its `plot.png` at `path`. An Error
/// naming gnuplot when it is not on PATH, is killed, or exits non-zero (with what it printed).
void run_gnuplot(const ScratchDir& scratch, const std::string& script, const std::string& path) {
  const std::string script_path = scratch.path("plot.gp"), log_path = scratch.path("gnuplot.log");
  write_text(script_path, script);
  posix_spawn_file_actions_t actions;
  posix_spawn_file_actions_init(&actions);
  posix_spawn_file_actions_addopen(&actions, 1, log_path.c_str(), O_WRONLY | O_CREAT | O_TRUNC, 0644);
  posix_spawn_file_actions_adddup2(&actions, 1, 2);
  std::string arg0 = "gnuplot";
  std::vector<char*> argv = {arg0.data(), const_cast<char*>(script_path.c_str()), nullptr};
  pid_t pid = 0;
  const int rc = posix_spawnp(&pid, "gnuplot", &actions, nullptr, argv.data(), environ);
  posix_spawn_file_actions_destroy(&actions);
  MOMP_REQUIRE(rc == 0, Error,
               path << ": cannot run gnuplot (" << std::strerror(rc)
                    << "); the plots need it on PATH: install gnuplot-nox (.ci/install-deps)");
  int status = 0;
  while (::waitpid(pid, &status, 0) < 0)
    MOMP_REQUIRE(errno == EINTR, Error, path << ": waiting for gnuplot: " << std::strerror(errno));
  std::string log;
  {
    std::ifstream in(log_path);
    std::ostringstream s;
    s << in.rdbuf();
    log = s.str();
  }
  // posix_spawnp reports a missing program through the child's exit status 127 on glibc.
  MOMP_REQUIRE(
      !(WIFEXITED(status) && WEXITSTATUS(status) == 127), Error,
      path << ": gnuplot was not found on PATH; the plots need it: install gnuplot-nox (.ci/install-deps)");
  MOMP_REQUIRE(WIFEXITED(status) && WEXITSTATUS(status) == 0, Error,
               path << ": gnuplot failed ("
                    << (WIFEXITED(status) ? "exit status " + std::to_string(WEXITSTATUS(status))
                                          : "killed by signal " + std::to_string(WTERMSIG(status)))
                    << ") on the script " << script_path << ":\n"
                    << log);
  write_file_atomic(path, read_file_bytes(scratch.path("plot.png")));
}

/// The lines every script starts with: the PNG terminal, no enhanced text (so '_' in a title
/// stays an underscore), missing values written as '?'.
std::string preamble(const ScratchDir& scratch, int width, int height) {
  std::ostringstream s;
  s << "set terminal pngcairo size " << width << "," << height << " font ',10' noenhanced\n"
    << "set output " << quoted(scratch.path("plot.png")) << "\n"
    << "set datafile missing '?'\n"
    << "set grid\n";
  return s.str();
}

}  // namespace

void plot_alpha_png(const std::string& path, const AlphaTable& alpha, const std::string& title) {
  MOMP_REQUIRE(!alpha.empty() && alpha.frames > 0 && alpha.values.size() == alpha.frames * alpha.experts,
               ShapeError,
               path << ": blending coefficients need frames x experts values, got " << alpha.values.size()
                    << " for " << alpha.frames << " x " << alpha.experts);
  ScratchDir scratch("alpha");
  std::ostringstream data;
  data.precision(6);
  for (size_t t = 0; t < alpha.frames; ++t) {
    data << t;
    for (size_t k = 0; k < alpha.experts; ++k) data << ' ' << alpha.row(t)[k];
    data << '\n';
  }
  write_text(scratch.path("alpha.dat"), data.str());
  std::ostringstream s;
  const std::string dat = quoted(scratch.path("alpha.dat"));
  s << preamble(scratch, 960, 400) << "set title " << quoted(title) << "\n"
    << "set xlabel 'frame'\nset ylabel 'blending coefficient alpha'\n"
    << "set yrange [0:1]\nset xrange [0:" << (alpha.frames > 1 ? alpha.frames - 1 : 1) << "]\n"
    << "set key outside right top\n"
    << "plot";
  for (size_t k = 0; k < alpha.experts; ++k)
    s << (k ? ", \\\n    " : " ") << dat << " using 1:" << k + 2 << " with lines lw 2 lc rgb '"
      << hex(expert_colour(k)) << "' title 'expert " << k << "'";
  s << "\n";
  run_gnuplot(scratch, s.str(), path);
}

void plot_training_curves_png(const std::string& path, const std::string& validations_jsonl) {
  std::ifstream in(validations_jsonl);
  MOMP_REQUIRE(in, DataError,
               validations_jsonl << ": cannot be read (momp train writes it into the run directory)");
  struct Row {
    double step = 0.0, dtw = 0.0;
    std::map<std::string, double> train;
  };
  std::vector<Row> rows;
  std::vector<std::string> terms;  // in order of first appearance
  size_t line_no = 0;
  for (std::string line; std::getline(in, line);) {
    ++line_no;
    if (line.find_first_not_of(" \t\r") == std::string::npos) continue;
    const std::string where = validations_jsonl + ":" + std::to_string(line_no);
    nlohmann::json j;
    try {
      j = nlohmann::json::parse(line);
    } catch (const nlohmann::json::exception& e) {
      throw DataError(where + ": not a JSON line (" + e.what() + ")");
    }
    Row r;
    for (const char* key : {"step", "dtw"}) {
      MOMP_REQUIRE(j.is_object() && j.contains(key) && j[key].is_number(), DataError,
                   where << ": no number under \"" << key << "\"");
    }
    r.step = j["step"].get<double>();
    r.dtw = j["dtw"].get<double>();
    if (j.contains("train") && j["train"].is_object())
      for (const auto& [name, v] : j["train"].items()) {
        if (!v.is_number()) continue;
        r.train[name] = v.get<double>();
        if (std::find(terms.begin(), terms.end(), name) == terms.end()) terms.push_back(name);
      }
    rows.push_back(std::move(r));
  }
  MOMP_REQUIRE(!rows.empty(), DataError, validations_jsonl << ": no validation line to plot");

  ScratchDir scratch("curves");
  bool all_positive = true;
  std::ostringstream data;
  data.precision(8);
  for (const Row& r : rows) {
    data << r.step << ' ' << r.dtw;
    for (const std::string& t : terms) {
      const auto it = r.train.find(t);
      if (it == r.train.end() || !std::isfinite(it->second)) {
        data << " ?";
      } else {
        data << ' ' << it->second;
        all_positive = all_positive && it->second > 0.0;
      }
    }
    data << '\n';
  }
  write_text(scratch.path("curves.dat"), data.str());
  std::ostringstream s;
  // The loss panel only when a validation line has train terms (the first can come before any).
  const std::string dat = quoted(scratch.path("curves.dat"));
  s << preamble(scratch, 960, terms.empty() ? 400 : 720) << "set multiplot layout " << (terms.empty() ? 1 : 2)
    << ",1 title " << quoted("training curves: " + validations_jsonl) << "\n"
    << "set lmargin at screen 0.09\nset rmargin at screen 0.80\n"
    << "set xlabel 'step'\nset ylabel 'dev DTW-MJE'\nset key off\n"
    << "plot " << dat << " using 1:2 with linespoints lw 2 pt 7 lc rgb '#1f77b4'\n";
  if (!terms.empty()) {
    s << "set ylabel 'train loss (window mean)'\nset key outside right top\n"
      << (all_positive ? "set logscale y\n" : "") << "plot";
    for (size_t i = 0; i < terms.size(); ++i)
      s << (i ? ", \\\n    " : " ") << dat << " using 1:" << i + 3 << " with linespoints lw 2 pt 7 lc rgb '"
        << hex(expert_colour(i)) << "' title " << quoted(terms[i]);
    s << "\n";
  }
  s << "unset multiplot\n";
  run_gnuplot(scratch, s.str(), path);
}

}  // namespace momp::render
