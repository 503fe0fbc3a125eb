// Atomic output writers (see atomic_output.hpp, docs/outputs.md).
#include "core/atomic_output.hpp"

#include <fcntl.h>
#include <sys/file.h>
#include <sys/stat.h>
#include <unistd.h>

#include <atomic>
#include <cerrno>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <regex>
#include <system_error>

namespace momp {

namespace fs = std::filesystem;

namespace {

std::string errno_text(int e) { return std::string(" (") + std::strerror(e) + ")"; }

[[noreturn]] void fail(const std::string& path, const std::string& what, int e = errno) {
  throw OutputError(path + ": " + what + (e ? errno_text(e) : std::string()));
}

std::string parent_or_dot(const std::string& path) {
  const fs::path p = fs::path(path).parent_path();
  return p.empty() ? "." : p.string();
}

/// fsync of a directory, which makes the renames and creations inside it durable. File systems
/// that cannot sync a directory answer EINVAL; that is not an error.
void fsync_dir(const std::string& dir) {
  const int fd = ::open(dir.c_str(), O_RDONLY | O_DIRECTORY | O_CLOEXEC);
  if (fd < 0) fail(dir, "cannot open the directory to fsync it");
  const int rc = ::fsync(fd), e = errno;
  ::close(fd);
  if (rc != 0 && e != EINVAL) fail(dir, "fsync of the directory failed", e);
}

void fsync_path(const std::string& path, bool is_dir) {
  if (is_dir) return fsync_dir(path);
  const int fd = ::open(path.c_str(), O_RDONLY | O_CLOEXEC);
  if (fd < 0) fail(path, "cannot open to fsync");
  const int rc = ::fsync(fd), e = errno;
  ::close(fd);
  if (rc != 0) fail(path, "fsync failed", e);
}

/// `dir` without a trailing separator, refused when replacing it would take the current
/// directory (or the root) with it.
std::string output_dir_path(const std::string& dir) {
  if (dir.empty()) throw OutputError("empty output directory name");
  fs::path p = fs::path(dir).lexically_normal();
  if (p.filename().empty()) p = p.parent_path();  // "out/run/" -> "out/run"
  std::error_code ec_full, ec_cwd;
  const fs::path full = fs::weakly_canonical(fs::absolute(p), ec_full);
  const fs::path cwd = fs::weakly_canonical(fs::current_path(), ec_cwd);
  const std::string f = full.string(), c = cwd.string();
  const bool under = c.size() > f.size() && c.compare(0, f.size(), f) == 0 && c[f.size()] == '/';
  const bool holds_cwd = !ec_full && !ec_cwd && (c == f || under);
  if (p.empty() || p == "." || p == ".." || full == full.root_path() || holds_cwd)
    throw OutputError(dir +
                      ": is the current directory or holds it; an output directory is "
                      "replaced or emptied as a whole, so give it a directory of its own");
  return p.string();
}

/// The kind named by dir/.momp-output, or "" when there is no marker.
std::string marker_kind(const std::string& dir) {
  std::ifstream in(dir + "/" + kOutputMarker);
  std::string kind;
  if (in) std::getline(in, kind);
  return kind;
}

/// Up to five entries of `dir` (all of them when fewer), for refusal messages; empty when
/// `dir` is missing or empty.
std::vector<std::string> some_entries(const std::string& dir, size_t* total) {
  std::vector<std::string> out;
  *total = 0;
  std::error_code ec;
  for (fs::directory_iterator it(dir, ec), end; !ec && it != end; it.increment(ec)) {
    if (out.size() < 5) out.push_back(it->path().filename().string());
    ++*total;
  }
  return out;
}

/// Why `dir` may not be taken over by a writer of `kind` without force, or "" when it may:
/// missing, empty, or carrying this kind's marker.
std::string foreign_reason(const std::string& dir, const std::string& kind, const char* flag) {
  std::error_code ec;
  const auto st = fs::symlink_status(dir, ec);
  if (ec || !fs::exists(st)) return "";
  if (!fs::is_directory(st)) return dir + ": exists and is not a directory; pass " + flag + " to replace it";
  size_t total = 0;
  const auto names = some_entries(dir, &total);
  if (total == 0) return "";
  const std::string marker = marker_kind(dir);
  if (marker == kind) return "";
  std::string list;
  for (const auto& n : names) list += (list.empty() ? "" : ", ") + n;
  if (total > names.size()) list += ", ... (" + std::to_string(total) + " entries)";
  return dir + ": not empty, and " +
         (marker.empty() ? std::string("momp did not write it")
                         : "it is a momp '" + marker + "' output, not a '" + kind + "' one") +
         " (" + list + "); pass " + flag + " to replace it";
}

bool all_digits(const std::string& s) {
  if (s.empty()) return false;
  for (char c : s)
    if (c < '0' || c > '9') return false;
  return true;
}

/// Removes the staging and set-aside siblings `<dir>.tmp.<pid>` / `<dir>.old.<pid>` that a
/// killed writer left. Only called with the output's lock held, so none of them is live.
void remove_stale_siblings(const std::string& dir) {
  const fs::path p(dir);
  const std::string name = p.filename().string();
  std::error_code ec;
  for (fs::directory_iterator it(parent_or_dot(dir), ec), end; !ec && it != end; it.increment(ec)) {
    const std::string n = it->path().filename().string();
    for (const char* tag : {".tmp.", ".old."}) {
      const std::string prefix = name + tag;
      if (n.size() > prefix.size() && n.compare(0, prefix.size(), prefix) == 0 &&
          all_digits(n.substr(prefix.size()))) {
        std::error_code rm;
        fs::remove_all(it->path(), rm);
      }
    }
  }
}

/// Removes the temporary files `<name>.tmp.<pid>.<n>` of killed AtomicFile writers under `dir`.
/// Only called with the output's lock held.
void remove_stale_temp_files(const std::string& dir) {
  static const std::regex temp_name(R"(.+\.tmp\.[0-9]+\.[0-9]+)");
  std::error_code ec;
  std::vector<fs::path> stale;
  for (fs::recursive_directory_iterator it(dir, ec), end; !ec && it != end; it.increment(ec))
    if (std::regex_match(it->path().filename().string(), temp_name)) stale.push_back(it->path());
  for (const auto& p : stale) {
    std::error_code rm;
    fs::remove(p, rm);
  }
}

/// Creates `dir` and its missing ancestors; returns the ones it created, deepest first.
std::vector<std::string> create_missing_dirs(const fs::path& dir) {
  std::vector<fs::path> missing;  // deepest first
  std::error_code ec;
  for (fs::path p = dir; !p.empty() && !fs::exists(fs::symlink_status(p, ec)); p = p.parent_path())
    missing.push_back(p);
  std::vector<std::string> created;
  for (auto it = missing.rbegin(); it != missing.rend(); ++it) {
    if (fs::create_directory(*it, ec))
      created.insert(created.begin(), it->string());
    else if (ec)
      throw OutputError(it->string() + ": cannot create: " + ec.message());
  }
  return created;
}

/// rmdir of each of `dirs` in order: only the empty ones go.
void remove_empty_dirs(const std::vector<std::string>& dirs) {
  for (const auto& d : dirs) ::rmdir(d.c_str());
}

void clear_directory(const std::string& dir) {
  std::error_code ec;
  for (fs::directory_iterator it(dir, ec), end; !ec && it != end; it.increment(ec)) {
    std::error_code rm;
    fs::remove_all(it->path(), rm);
    if (rm) throw OutputError(it->path().string() + ": cannot remove: " + rm.message());
  }
  if (ec) throw OutputError(dir + ": cannot list: " + ec.message());
}

}  // namespace

// ---- AtomicFile ----

AtomicFile::Buffer::Buffer(int fd) : fd_(fd), buf_(size_t(1) << 16) {
  setp(buf_.data(), buf_.data() + buf_.size());
}

bool AtomicFile::Buffer::write_raw(const char* p, size_t n) {
  while (n > 0) {
    const ssize_t w = ::write(fd_, p, n);
    if (w < 0) {
      if (errno == EINTR) continue;
      error_ = errno;
      return false;
    }
    p += w;
    n -= size_t(w);
  }
  return true;
}

bool AtomicFile::Buffer::flush_all() {
  const bool ok = write_raw(pbase(), size_t(pptr() - pbase()));
  setp(buf_.data(), buf_.data() + buf_.size());
  return ok;
}

AtomicFile::Buffer::int_type AtomicFile::Buffer::overflow(int_type ch) {
  if (!flush_all()) return traits_type::eof();
  if (!traits_type::eq_int_type(ch, traits_type::eof())) {
    *pptr() = traits_type::to_char_type(ch);
    pbump(1);
  }
  return traits_type::not_eof(ch);
}

int AtomicFile::Buffer::sync() { return flush_all() ? 0 : -1; }

std::streamsize AtomicFile::Buffer::xsputn(const char* s, std::streamsize n) {
  const size_t count = size_t(n);
  if (count > size_t(epptr() - pptr())) {
    if (!flush_all()) return 0;
    if (count >= buf_.size()) return write_raw(s, count) ? n : 0;  // large blocks go straight
  }
  std::memcpy(pptr(), s, count);
  pbump(int(count));
  return n;
}

AtomicFile::AtomicFile(std::string path) : path_(std::move(path)), stream_(nullptr) {
  static std::atomic<unsigned> counter{0};
  temp_ = path_ + ".tmp." + std::to_string(::getpid()) + "." + std::to_string(counter++);
  fd_ = ::open(temp_.c_str(), O_WRONLY | O_CREAT | O_TRUNC | O_CLOEXEC, 0644);
  if (fd_ < 0) fail(temp_, "cannot create the temporary file");
  buffer_ = std::make_unique<Buffer>(fd_);
  stream_.rdbuf(buffer_.get());
}

AtomicFile::~AtomicFile() {
  if (fd_ >= 0) ::close(fd_);
  if (!committed_) ::unlink(temp_.c_str());
}

void AtomicFile::commit() {
  MOMP_CHECK(!committed_, path_ << ": AtomicFile committed twice");
  stream_.flush();
  if (!stream_ || buffer_->error() != 0) fail(temp_, "write failed", buffer_->error());
  if (::fsync(fd_) != 0) fail(temp_, "fsync failed");
  const int rc = ::close(fd_);
  fd_ = -1;
  if (rc != 0) fail(temp_, "close failed");
  if (::rename(temp_.c_str(), path_.c_str()) != 0) fail(path_, "rename of " + temp_ + " failed");
  committed_ = true;
  fsync_dir(parent_or_dot(path_));
}

void write_file_atomic(const std::string& path, const std::string& bytes) {
  AtomicFile f(path);
  f.stream().write(bytes.data(), std::streamsize(bytes.size()));
  f.commit();
}

// ---- OutputLock ----

OutputLock::OutputLock(const std::string& output, const std::string& purpose) {
  fs::path out = fs::path(output).lexically_normal();
  if (out.filename().empty()) out = out.parent_path();
  lock_path_ = out.string() + ".lock";
  try {
    acquire(out.string(), out.parent_path().string(), purpose);
  } catch (...) {
    remove_empty_dirs(created_);
    throw;
  }
}

void OutputLock::acquire(const std::string& output, const std::string& parent, const std::string& purpose) {
  // A releasing holder unlinks the lock file while still holding it, so the file we opened
  // may be gone (or replaced) by the time flock succeeds: then retry on the current file. A
  // refused writer beside us may also remove the parent directory it created (ENOENT): retry.
  for (int attempt = 0;; ++attempt) {
    const std::vector<std::string> made = create_missing_dirs(parent);
    created_.insert(created_.end(), made.begin(), made.end());
    fd_ = ::open(lock_path_.c_str(), O_RDWR | O_CREAT | O_CLOEXEC, 0644);
    if (fd_ < 0 && errno == ENOENT && attempt < 100) continue;
    if (fd_ < 0) fail(lock_path_, "cannot create the lock file");
    if (::flock(fd_, LOCK_EX | LOCK_NB) != 0) {
      const int e = errno;
      char holder[256] = {};
      const ssize_t n = ::pread(fd_, holder, sizeof holder - 1, 0);
      ::close(fd_);
      fd_ = -1;
      std::string who = n > 0 ? std::string(holder, size_t(n)) : std::string();
      while (!who.empty() && (who.back() == '\n' || who.back() == ' ')) who.pop_back();
      if (e == EWOULDBLOCK)
        throw OutputError(output + ": another writer holds it (" +
                          (who.empty() ? std::string("holder not recorded yet") : who) + "; lock file " +
                          lock_path_ + "). Wait for it to finish or choose another output");
      fail(lock_path_, "flock failed", e);
    }
    struct stat held {
    }, now{};
    if (::fstat(fd_, &held) == 0 && ::stat(lock_path_.c_str(), &now) == 0 && held.st_dev == now.st_dev &&
        held.st_ino == now.st_ino)
      break;
    ::close(fd_);
    fd_ = -1;
    if (attempt == 100) throw OutputError(lock_path_ + ": the lock file keeps changing");
  }
  const std::string text = "pid " + std::to_string(::getpid()) + ": " + purpose + "\n";
  if (::ftruncate(fd_, 0) != 0 || ::pwrite(fd_, text.data(), text.size(), 0) != ssize_t(text.size())) {
    const int e = errno;
    ::unlink(lock_path_.c_str());
    ::close(fd_);
    fd_ = -1;
    fail(lock_path_, "cannot record the holder", e);
  }
}

OutputLock::~OutputLock() {
  if (fd_ < 0) return;
  ::unlink(lock_path_.c_str());  // while still locked: see the constructor
  ::close(fd_);
  remove_empty_dirs(created_);
}

// ---- OneShotOutputDir ----

OneShotOutputDir::OneShotOutputDir(const std::string& dir, bool force, const std::string& kind)
    : dir_(output_dir_path(dir)),
      staging_(dir_ + ".tmp." + std::to_string(::getpid())),
      kind_(kind),
      lock_(dir_, "momp " + kind) {
  remove_stale_siblings(dir_);
  if (!force)
    if (std::string why = foreign_reason(dir_, kind_, "--force"); !why.empty()) throw OutputError(why);
  std::error_code ec;
  fs::create_directory(staging_, ec);
  if (ec) throw OutputError(staging_ + ": cannot create the staging directory: " + ec.message());
  try {
    write_file_atomic(path(kOutputMarker), kind_ + "\n");
  } catch (...) {
    fs::remove_all(staging_, ec);
    throw;
  }
}

OneShotOutputDir::~OneShotOutputDir() {
  if (committed_) return;
  std::error_code ec;
  fs::remove_all(staging_, ec);
}

std::string OneShotOutputDir::path(const std::string& name) const {
  return (fs::path(staging_) / name).string();
}

void OneShotOutputDir::commit() {
  MOMP_CHECK(!committed_, dir_ << ": OneShotOutputDir committed twice");
  // Every file durable before the directory becomes visible under its final name.
  std::error_code ec;
  for (fs::recursive_directory_iterator it(staging_, ec), end; !ec && it != end; it.increment(ec)) {
    const auto st = it->symlink_status();
    if (fs::is_regular_file(st) || fs::is_directory(st))
      fsync_path(it->path().string(), fs::is_directory(st));
  }
  if (ec) throw OutputError(staging_ + ": cannot list: " + ec.message());
  fsync_dir(staging_);

  const std::string parent = parent_or_dot(dir_);
  const bool exists = fs::exists(fs::symlink_status(dir_, ec));
  std::string old;  // where the previous output ends up, to be removed
  if (!exists) {
    if (::rename(staging_.c_str(), dir_.c_str()) != 0) fail(dir_, "rename of " + staging_ + " failed");
  } else {
#ifdef RENAME_EXCHANGE
    // One step: readers see the old directory, then the new one, never neither.
    if (::renameat2(AT_FDCWD, staging_.c_str(), AT_FDCWD, dir_.c_str(), RENAME_EXCHANGE) == 0) {
      old = staging_;
    } else if (errno != EINVAL && errno != ENOSYS) {
      fail(dir_, "exchange with " + staging_ + " failed");
    }
#endif
    if (old.empty()) {
      // No atomic exchange on this file system: set the old output aside, then move the new
      // one in (a reader can find no directory for that moment, never a mixed one).
      old = dir_ + ".old." + std::to_string(::getpid());
      if (::rename(dir_.c_str(), old.c_str()) != 0) fail(dir_, "cannot set the old output aside");
      if (::rename(staging_.c_str(), dir_.c_str()) != 0) {
        const int e = errno;
        ::rename(old.c_str(), dir_.c_str());
        fail(dir_, "rename of " + staging_ + " failed", e);
      }
    }
  }
  committed_ = true;
  fsync_dir(parent);
  if (!old.empty()) fs::remove_all(old, ec);  // a leftover is swept by the next writer
}

// ---- RunDir ----

RunDir::RunDir(const std::string& dir, bool overwrite, const std::string& kind)
    : dir_(output_dir_path(dir)), kind_(kind), lock_(dir_, "momp " + kind), overwrite_(overwrite) {
  if (overwrite_) return;  // open() empties whatever is there
  if (std::string why = foreign_reason(dir_, kind_, "--overwrite"); !why.empty()) throw OutputError(why);
  reopened_ = marker_kind(dir_) == kind_;
}

void RunDir::open() {
  MOMP_CHECK(!opened_, dir_ << ": RunDir opened twice");
  std::error_code ec;
  const auto st = fs::symlink_status(dir_, ec);
  if (overwrite_ && !ec && fs::exists(st)) {
    if (fs::is_directory(st)) {
      clear_directory(dir_);
    } else {
      fs::remove(dir_, ec);
      if (ec) throw OutputError(dir_ + ": cannot remove: " + ec.message());
    }
  }
  fs::create_directories(dir_, ec);
  if (ec) throw OutputError(dir_ + ": cannot create: " + ec.message());
  remove_stale_temp_files(dir_);
  opened_ = true;
  if (marker_kind(dir_) != kind_) write_file(kOutputMarker, kind_ + "\n");
}

std::string RunDir::file(const std::string& name) const { return (fs::path(dir_) / name).string(); }

void RunDir::write_file(const std::string& name, const std::string& bytes) {
  MOMP_CHECK(opened_, dir_ << ": RunDir written before open()");
  const fs::path p = file(name);
  std::error_code ec;
  fs::create_directories(p.parent_path(), ec);
  if (ec) throw OutputError(p.parent_path().string() + ": cannot create: " + ec.message());
  write_file_atomic(p.string(), bytes);
}

}  // namespace momp
