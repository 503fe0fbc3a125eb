// Writing momp's outputs so that a reader sees a whole old or a whole new output, never a mix
// (docs/outputs.md). One helper per need, used by every writer:
//   write_file_atomic / AtomicFile  one file: temporary sibling, fsync, rename, fsync of the dir
//   OutputLock                      one writer per output: flock on the sibling <output>.lock
//   OneShotOutputDir                a directory written in one go (`momp synth`, produce, tables):
//                                   filled as a temporary sibling, then swapped into place
//   RunDir                          a long-lived directory (a training run): locked and checked
//                                   first, created or emptied only by open(), each file
//                                   replaced atomically
// Both directory kinds refuse a non-empty directory they did not write (no marker file of the
// same kind) unless forced (`--force`, `--overwrite` for a run). POSIX only (Linux: flock,
// fsync, renameat2).
#pragma once
#include <cstddef>
#include <memory>
#include <ostream>
#include <streambuf>
#include <string>
#include <vector>

#include "core/error.hpp"

namespace momp {

/// An output that cannot be written as asked: another process is writing it, it holds files
/// momp did not write (and it was not forced), or a write, fsync or rename failed. The message
/// names the path.
class OutputError : public Error {
 public:
  using Error::Error;
};

/// Name of the marker file a momp directory output carries; its one line names the kind of
/// writer ("synth", "run", ...).
inline constexpr const char* kOutputMarker = ".momp-output";

/// Writes `bytes` to `path` atomically: a temporary sibling is written, fsynced and renamed over
/// `path`, then the directory is fsynced. A reader (or a crash) sees the old file or the new
/// one, never a part. Throws OutputError naming the path.
void write_file_atomic(const std::string& path, const std::string& bytes);

/// Streaming form of write_file_atomic. The temporary sibling is `<path>.tmp.<pid>.<n>`;
/// commit() flushes, fsyncs, renames it over `path` and fsyncs the directory. Destroyed
/// without commit() (an exception, an early return), it removes the temporary file and leaves
/// `path` as it was; the destructor never throws. A killed process can leave the temporary
/// file behind, never a damaged `path`.
class AtomicFile {
 public:
  explicit AtomicFile(std::string path);
  ~AtomicFile();
  AtomicFile(const AtomicFile&) = delete;
  AtomicFile& operator=(const AtomicFile&) = delete;

  /// Binary stream into the temporary file (valid until commit()).
  std::ostream& stream() { return stream_; }
  void commit();
  const std::string& path() const { return path_; }
  const std::string& temp_path() const { return temp_; }

 private:
  class Buffer : public std::streambuf {
   public:
    explicit Buffer(int fd);
    bool flush_all();  ///< false on a write error (then error() is its errno)
    int error() const { return error_; }

   protected:
    int_type overflow(int_type ch) override;
    int sync() override;
    std::streamsize xsputn(const char* s, std::streamsize n) override;

   private:
    bool write_raw(const char* p, size_t n);
    int fd_;
    int error_ = 0;
    std::vector<char> buf_;
  };

  std::string path_, temp_;
  int fd_ = -1;
  std::unique_ptr<Buffer> buffer_;
  std::ostream stream_;
  bool committed_ = false;
};

/// An exclusive lock on an output (a file or directory path), held from construction to
/// destruction: flock on the sibling `<output>.lock`, which records the holder's pid and
/// `purpose` and is removed on release, with the parent directories the lock created when
/// they are still empty (a refused writer leaves nothing behind). A second holder of the same
/// output, in this process or another, gets OutputError naming the output, the lock file and
/// the holder. The lock dies with its process, so a killed writer never leaves a stale lock.
class OutputLock {
 public:
  OutputLock(const std::string& output, const std::string& purpose);
  ~OutputLock();
  OutputLock(const OutputLock&) = delete;
  OutputLock& operator=(const OutputLock&) = delete;
  const std::string& lock_path() const { return lock_path_; }

 private:
  void acquire(const std::string& output, const std::string& parent, const std::string& purpose);
  std::string lock_path_;
  std::vector<std::string> created_;  ///< parent directories this lock created, deepest first
  int fd_ = -1;
};

/// A directory output written in one go. The constructor locks `dir`, refuses it when it
/// exists non-empty without a marker of this `kind` (OutputError, unless `force`), and creates
/// the empty staging directory `<dir>.tmp.<pid>`. Write every file under staging() (path()
/// joins a name to it), then commit(): every file is fsynced and the staging directory swaps
/// places with `dir` in one rename (the old contents are then removed), so readers see the
/// whole old output or the whole new one. Destroyed without commit(), it removes the staging
/// directory and leaves `dir` untouched. Never `.`, `/` or a directory holding the current one.
class OneShotOutputDir {
 public:
  OneShotOutputDir(const std::string& dir, bool force, const std::string& kind);
  ~OneShotOutputDir();
  OneShotOutputDir(const OneShotOutputDir&) = delete;
  OneShotOutputDir& operator=(const OneShotOutputDir&) = delete;

  const std::string& dir() const { return dir_; }
  const std::string& staging() const { return staging_; }
  std::string path(const std::string& name) const;
  void commit();

 private:
  std::string dir_, staging_, kind_;
  OutputLock lock_;
  bool committed_ = false;
};

/// A long-lived output directory (a training run), taken in two steps so that a caller can
/// still refuse after the checks without having changed anything. The constructor locks `dir`
/// for the object's lifetime and checks it, writing nothing: a missing or empty directory is
/// accepted; one carrying a marker of this `kind` is accepted as a run to reopen (reopened()
/// is true unless `overwrite`; the caller decides whether to resume); any other non-empty one
/// is refused (OutputError) unless `overwrite`. open() then creates the directory, or empties
/// it with `overwrite`, and writes the marker. Destroyed before open(), it leaves `dir` as it
/// was. file(name) may be read before open(); files go in after it, through write_file() or an
/// AtomicFile on file(name), so each is replaced whole.
class RunDir {
 public:
  RunDir(const std::string& dir, bool overwrite, const std::string& kind = "run");
  RunDir(const RunDir&) = delete;
  RunDir& operator=(const RunDir&) = delete;

  void open();
  const std::string& dir() const { return dir_; }
  bool reopened() const { return reopened_; }
  std::string file(const std::string& name) const;
  void write_file(const std::string& name, const std::string& bytes);

 private:
  std::string dir_, kind_;
  OutputLock lock_;
  bool overwrite_ = false, reopened_ = false, opened_ = false;
};

}  // namespace momp
