// PT-format loader. One LineReader per file walks the files in lock step, line by line; the
// skeleton and primitive lines are tokenised from the read buffer, never stored as text.
#include "experiments/data/pt_loader.hpp"

#include <sys/stat.h>

#include <cerrno>
#include <cfloat>
#include <charconv>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <fstream>
#include <memory>
#include <sstream>

#include "core/error.hpp"
#include "experiments/data/gloss_clean.hpp"

namespace momp {
namespace {

constexpr double kLoadOffset = 1e-8;  // PT's loader adds it to every value, counter included
constexpr size_t kMaxToken = 64;      // longer tokens are never numbers here

bool file_exists(const std::string& path) {
  struct stat st;
  return ::stat(path.c_str(), &st) == 0 && S_ISREG(st.st_mode);
}

bool is_space(int c) { return c == ' ' || c == '\t' || c == '\r' || c == '\v' || c == '\f'; }

/// Buffered reader over one file with 1-based line numbers. Use begin_line() to start a line,
/// then either next_token() until it returns false or rest_of_line().
class LineReader {
 public:
  explicit LineReader(std::string path) : path_(std::move(path)), buf_(1 << 16) {
    struct stat st;
    if (::stat(path_.c_str(), &st) == 0 && S_ISDIR(st.st_mode))
      throw DataError(path_ + ": is a directory, expected a file");
    file_ = std::fopen(path_.c_str(), "rb");
    if (!file_) throw DataError(path_ + ": cannot open: " + std::strerror(errno));
  }
  ~LineReader() {
    if (file_) std::fclose(file_);
  }
  LineReader(const LineReader&) = delete;
  LineReader& operator=(const LineReader&) = delete;

  const std::string& path() const { return path_; }
  size_t line() const { return line_; }
  std::string where() const { return path_ + ":" + std::to_string(line_); }

  /// Starts the next line; false when the file has no more lines.
  bool begin_line() {
    if (peek() == EOF) return false;
    ++line_;
    in_line_ = true;
    return true;
  }

  /// Next whitespace-separated token of the current line into `tok` (at most kMaxToken chars
  /// kept, `len` is the full length). False at the end of the line (the newline is consumed).
  bool next_token(char* tok, size_t* len) {
    if (!in_line_) return false;
    int c = peek();
    while (is_space(c)) {
      get();
      c = peek();
    }
    if (c == '\n' || c == EOF) {
      if (c == '\n') get();
      in_line_ = false;
      return false;
    }
    size_t n = 0;
    while (c != EOF && c != '\n' && !is_space(c)) {
      if (n < kMaxToken) tok[n] = static_cast<char>(c);
      ++n;
      get();
      c = peek();
    }
    *len = n;
    return true;
  }

  /// The rest of the current line, trimmed (for the short text files).
  std::string rest_of_line() {
    std::string s;
    for (int c = get(); c != EOF && c != '\n'; c = get()) s.push_back(static_cast<char>(c));
    in_line_ = false;
    size_t b = 0, e = s.size();
    while (b < e && is_space(static_cast<unsigned char>(s[b]))) ++b;
    while (e > b && is_space(static_cast<unsigned char>(s[e - 1]))) --e;
    return s.substr(b, e - b);
  }

  /// Counts the whitespace-separated tokens of the rest of the current line without copying
  /// them (the newline is consumed).
  size_t count_line_tokens() {
    size_t n = 0;
    bool in_token = false;
    // Straight over the buffer, a chunk at a time: about 4x faster than get() per character.
    while (pos_ < end_ || fill()) {
      const char* p = buf_.data() + pos_;
      const char* end = buf_.data() + end_;
      const char* newline = static_cast<const char*>(std::memchr(p, '\n', static_cast<size_t>(end - p)));
      const char* stop = newline ? newline : end;
      for (; p < stop; ++p) {
        const bool space = is_space(static_cast<unsigned char>(*p));
        n += !space && !in_token;
        in_token = !space;
      }
      pos_ = static_cast<size_t>(stop - buf_.data()) + (newline ? 1 : 0);
      if (newline) break;
    }
    in_line_ = false;
    return n;
  }

  /// Skips the rest of the current line.
  void skip_line() {
    for (int c = get(); c != EOF && c != '\n'; c = get()) {
    }
    in_line_ = false;
  }

  /// Lines left from here on (used only to word a line-count error).
  size_t count_remaining_lines() {
    size_t n = 0;
    while (begin_line()) {
      skip_line();
      ++n;
    }
    return n;
  }

 private:
  int peek() {
    if (pos_ == end_ && !fill()) return EOF;
    return static_cast<unsigned char>(buf_[pos_]);
  }
  int get() {
    int c = peek();
    if (c != EOF) ++pos_;
    return c;
  }
  bool fill() {
    if (eof_) return false;
    end_ = std::fread(buf_.data(), 1, buf_.size(), file_);
    pos_ = 0;
    if (end_ == 0) {
      if (std::ferror(file_)) throw DataError(path_ + ": read error: " + std::strerror(errno));
      eof_ = true;
      return false;
    }
    return true;
  }

  std::string path_;
  std::FILE* file_ = nullptr;
  std::vector<char> buf_;
  size_t pos_ = 0, end_ = 0, line_ = 0;
  bool eof_ = false, in_line_ = false;
};

std::string token_text(const char* tok, size_t len) {
  std::string s(tok, len < kMaxToken ? len : kMaxToken);
  if (len > kMaxToken) s += "...";
  return s;
}

/// Parses one skeleton value; returns an error text or "" on success.
std::string parse_value(const char* tok, size_t len, double* out) {
  if (len > kMaxToken) return "is not a number";
  const char* b = tok;
  const char* e = tok + len;
  if (b < e && *b == '+') ++b;  // Python's float() accepts a leading '+'
  auto r = std::from_chars(b, e, *out);
  if (r.ec == std::errc::result_out_of_range) return "is out of range (Inf)";
  if (r.ec != std::errc() || r.ptr != e) return "is not a number";
  if (std::isnan(*out)) return "is NaN";
  if (std::isinf(*out)) return "is Inf";
  // Frames are float32 on the device: a larger magnitude would become Inf there.
  if (std::fabs(*out) > FLT_MAX) return "is outside float range (magnitude above 3.4e38)";
  return "";
}

/// Parses `primitive:glosspos` (integers >= -1).
bool parse_prim(const char* tok, size_t len, int* prim, int* pos) {
  if (len > kMaxToken) return false;
  const char* e = tok + len;
  const char* colon = static_cast<const char*>(std::memchr(tok, ':', len));
  if (!colon) return false;
  auto r1 = std::from_chars(tok, colon, *prim);
  if (r1.ec != std::errc() || r1.ptr != colon) return false;
  auto r2 = std::from_chars(colon + 1, e, *pos);
  if (r2.ec != std::errc() || r2.ptr != e) return false;
  return *prim >= -1 && *pos >= -1;
}

[[noreturn]] void fail_at(const LineReader& r, const std::string& what) {
  throw DataError(r.where() + ": " + what);
}

/// Parses the values of one skels line, frames 0, k, 2k, ... kept in `kept`; returns how many
/// values the line has.
size_t parse_skels_values(LineReader& r, int skip, std::vector<float>& kept) {
  char tok[kMaxToken];
  size_t len = 0, count = 0;
  std::string first_error;  // a one-token line is skipped whatever it holds, as in PT
  const size_t keep_every = static_cast<size_t>(kFrameValues) * static_cast<size_t>(skip);
  while (r.next_token(tok, &len)) {
    if (count == 1 && !first_error.empty()) fail_at(r, first_error);
    double v = 0;
    std::string err = parse_value(tok, len, &v);
    if (!err.empty()) {
      std::string msg = "value " + std::to_string(count + 1) + " ('" + token_text(tok, len) + "') " + err;
      if (count == 0) {
        first_error = msg;
      } else {
        fail_at(r, msg);
      }
    }
    if (count % keep_every < static_cast<size_t>(kFrameValues))
      kept.push_back(static_cast<float>(v + kLoadOffset));
    ++count;
  }
  return count;
}

/// One skels line: its values parsed into `kept` (frames 0, k, 2k, ...) or, without
/// parse_values, only counted. Returns the number of values on the line (0 or 1 means PT skips
/// the line).
size_t read_skels_line(LineReader& r, const LoadOptions& opt, std::vector<float>& kept) {
  kept.clear();
  const size_t count =
      opt.parse_values ? parse_skels_values(r, opt.skip_frames, kept) : r.count_line_tokens();
  if (count > 1 && count % kFrameValues != 0)
    fail_at(r, std::to_string(count) + " values is not a multiple of " + std::to_string(kFrameValues) +
                   " (150 joint values + 1 counter per frame)");
  return count;
}

/// One .prims line: `frames` tokens, frames 0, k, 2k, ... kept.
void parse_prims_line(LineReader& r, size_t frames, int skip, int gloss_tokens, Sequence& seq) {
  seq.prim.clear();
  seq.prim_gloss_pos.clear();
  char tok[kMaxToken];
  size_t len = 0, count = 0;
  while (r.next_token(tok, &len)) {
    int p = 0, g = 0;
    if (!parse_prim(tok, len, &p, &g))
      fail_at(r, "frame " + std::to_string(count + 1) + ": '" + token_text(tok, len) +
                     "' is not primitive:glosspos (integers >= -1, -1:-1 for rest)");
    if (gloss_tokens >= 0 && g >= gloss_tokens)
      fail_at(r, "frame " + std::to_string(count + 1) + ": gloss position " + std::to_string(g) +
                     " is past the " + std::to_string(gloss_tokens) + " glosses of the gloss line as loaded");
    if (count % static_cast<size_t>(skip) == 0) {
      seq.prim.push_back(p);
      seq.prim_gloss_pos.push_back(g);
    }
    ++count;
  }
  if (count != frames)
    fail_at(r,
            std::to_string(count) + " primitive labels for " + std::to_string(frames) + " skeleton frames");
}

/// PT's train length filter (max_sent_length; the vocabularies see train through this loader,
/// so this is the rule for both): a sequence is dropped when its source tokens (without </s>)
/// or its frames kept after skip_frames exceed the limit.
bool too_long(size_t source_tokens, size_t kept_frames, int max_sent_length) {
  const size_t limit = static_cast<size_t>(max_sent_length);
  return source_tokens > limit || kept_frames > limit;
}

}  // namespace

const std::string& source_line(const Sequence& seq, const std::string& src) {
  if (src == "gloss") return seq.gloss;
  return seq.text;
}

std::vector<std::string> split_tokens(const std::string& line) {
  std::vector<std::string> out;
  std::istringstream in(line);
  for (std::string t; in >> t;) out.push_back(std::move(t));
  return out;
}

size_t count_tokens(const std::string& line) {
  size_t n = 0;
  bool in_token = false;
  for (char c : line) {
    bool space = c == ' ' || c == '\t' || c == '\n' || c == '\r' || c == '\v' || c == '\f';
    if (!space && !in_token) ++n;
    in_token = !space;
  }
  return n;
}

std::vector<std::string> read_lines(const std::string& path, bool clean_gloss) {
  LineReader r(path);
  std::vector<std::string> out;
  while (r.begin_line()) {
    std::string line = r.rest_of_line();
    out.push_back(clean_gloss ? clean_phoenix_gloss(line) : std::move(line));
  }
  return out;
}

Split load_pt_split(const std::string& name, const std::string& prefix, const LoadOptions& opt,
                    LoadReport* report) {
  if (opt.skip_frames < 1) throw DataError(prefix + ": skip_frames must be >= 1");
  if (opt.src != "text" && opt.src != "gloss")
    throw DataError(prefix + ": src must be 'text' or 'gloss', got '" + opt.src + "'");
  if (opt.src == "gloss" && opt.gloss.empty() && opt.require_all)
    throw DataError(prefix + ": src 'gloss' needs a gloss file extension");

  LoadReport rep;
  LineReader skels(split_file(prefix, opt.trg));
  std::unique_ptr<LineReader> text, gloss, files, prims;
  std::string text_path = split_file(prefix, "text");
  bool text_wanted = (opt.src == "text" && opt.require_all) ||
                     ((opt.text_if_present || !opt.require_all) && file_exists(text_path));
  if (text_wanted) text = std::make_unique<LineReader>(text_path);
  std::string gloss_path = split_file(prefix, opt.gloss), files_path = split_file(prefix, opt.files);
  if (!opt.gloss.empty() && (opt.require_all || file_exists(gloss_path)))
    gloss = std::make_unique<LineReader>(gloss_path);
  if (!opt.files.empty() && (opt.require_all || file_exists(files_path)))
    files = std::make_unique<LineReader>(files_path);
  std::string prims_path = split_file(prefix, "prims");
  if (opt.prims_if_present && file_exists(prims_path)) prims = std::make_unique<LineReader>(prims_path);
  rep.has_text = text != nullptr;
  rep.has_gloss = gloss != nullptr;
  rep.has_files = files != nullptr;
  rep.has_prims = prims != nullptr;
  LineReader* others[] = {text.get(), gloss.get(), files.get(), prims.get()};

  Split split;
  split.name = name;
  split.prefix = prefix;
  std::vector<float> kept;
  kept.reserve(static_cast<size_t>(kFrameValues) * 512);
  while (skels.begin_line()) {
    ++rep.lines;
    for (LineReader* o : others) {
      if (o && !o->begin_line())
        throw DataError(o->path() + ": has " + std::to_string(o->line()) + " lines, but " + skels.path() +
                        " has more (line " + std::to_string(skels.line()) + ")");
    }
    Sequence seq;
    if (text) seq.text = text->rest_of_line();
    if (gloss) {
      std::string line = gloss->rest_of_line();
      seq.gloss = opt.gloss_cleanup == GlossCleanup::phoenix ? clean_phoenix_gloss(line) : std::move(line);
    }
    if (files) seq.id = files->rest_of_line();

    size_t count = read_skels_line(skels, opt, kept);
    if (count <= 1) {  // PT: `if len(trg_line) == 1: continue`
      ++rep.skipped_empty;
      if (prims) prims->skip_line();
      continue;
    }
    size_t all_frames = count / kFrameValues;
    if (prims)
      parse_prims_line(*prims, all_frames, opt.skip_frames,
                       gloss ? static_cast<int>(count_tokens(seq.gloss)) : -1, seq);
    // Frames 0, k, 2k, ...: the count parse_skels_values keeps, also when values are only counted.
    const size_t skip = static_cast<size_t>(opt.skip_frames);
    seq.frames = (all_frames + skip - 1) / skip;
    if (opt.length_filter &&
        too_long(count_tokens(source_line(seq, opt.src)), seq.frames, opt.max_sent_length)) {
      ++rep.dropped_long;
      continue;
    }
    seq.values.assign(kept.begin(), kept.end());
    split.sequences.push_back(std::move(seq));
  }
  for (LineReader* o : others) {
    if (o && o->begin_line()) {
      size_t extra = 1;
      o->skip_line();
      extra += o->count_remaining_lines();
      throw DataError(o->path() + ": has " + std::to_string(rep.lines + extra) + " lines, but " +
                      skels.path() + " has " + std::to_string(rep.lines) + " (first extra line " +
                      std::to_string(rep.lines + 1) + ")");
    }
  }
  if (split.sequences.empty()) {
    std::ostringstream msg;
    msg << skels.path() << ": split '" << name << "' is empty (" << rep.lines << " lines";
    if (rep.skipped_empty) msg << ", " << rep.skipped_empty << " without frames";
    if (rep.dropped_long)
      msg << ", " << rep.dropped_long << " longer than max_sent_length " << opt.max_sent_length;
    msg << ")";
    throw DataError(msg.str());
  }
  if (report) *report = rep;
  return split;
}

}  // namespace momp
