// Atomic output writers (core/atomic_output.hpp, docs/outputs.md): files replaced whole, no
// trace of a writer that never committed, one writer per output, no silent takeover of a
// directory momp did not write, and a killed writer (a forked child that _exit()s before
// commit) leaves the previous output readable.
#include <catch2/catch.hpp>

#include <signal.h>
#include <sys/wait.h>
#include <unistd.h>

#include <filesystem>
#include <fstream>
#include <set>
#include <sstream>
#include <string>
#include <vector>

#include "core/atomic_output.hpp"
#include "core/checkpoint.hpp"

namespace fs = std::filesystem;
using namespace momp;

namespace {

/// A fresh, empty directory under the system temp dir.
std::string temp_dir(const std::string& tag) {
  fs::path p = fs::temp_directory_path() / ("momp-test-atomic-" + tag + "-" + std::to_string(::getpid()));
  fs::remove_all(p);
  fs::create_directories(p);
  return p.string();
}

std::string read_all(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  std::stringstream ss;
  ss << in.rdbuf();
  return ss.str();
}

std::set<std::string> names_in(const std::string& dir) {
  std::set<std::string> out;
  for (const auto& e : fs::directory_iterator(dir)) out.insert(e.path().filename().string());
  return out;
}

/// The message of the OutputError that `fn` throws (fails the test when it throws none).
template <class Fn>
std::string output_error(Fn fn) {
  try {
    fn();
  } catch (const OutputError& e) {
    return e.what();
  }
  FAIL("expected OutputError");
  return "";
}

bool contains(const std::string& text, const std::string& part) {
  return text.find(part) != std::string::npos;
}

/// Ends a forked child on the spot, as a kill would: no destructor runs, nothing commits.
[[noreturn]] void die_now() { ::_exit(0); }

/// Runs `child` in a forked process; `child` must end by calling die_now() inside the scope of
/// the writer it abandons.
template <class Fn>
void in_killed_child(Fn child) {
  const pid_t pid = ::fork();
  REQUIRE(pid >= 0);
  if (pid == 0) {
    try {
      child();
    } catch (...) {
    }
    ::_exit(2);  // child() returned or threw instead of dying
  }
  int status = 0;
  REQUIRE(::waitpid(pid, &status, 0) == pid);
  REQUIRE(WIFEXITED(status));
  REQUIRE(WEXITSTATUS(status) == 0);
}

}  // namespace

TEST_CASE("write_file_atomic replaces a file whole and leaves no temporary file", "[atomic]") {
  const std::string dir = temp_dir("file");
  const std::string path = dir + "/out.txt";
  write_file_atomic(path, "first\n");
  CHECK(read_all(path) == "first\n");
  write_file_atomic(path, std::string(300000, 'x'));  // more than the stream's buffer
  CHECK(read_all(path) == std::string(300000, 'x'));
  CHECK(names_in(dir) == std::set<std::string>{"out.txt"});
  CHECK(contains(output_error([&] { write_file_atomic(dir + "/no/such/dir/f", "x"); }),
                 dir + "/no/such/dir/f"));
  fs::remove_all(dir);
}

TEST_CASE("an AtomicFile without commit leaves the previous file and no temporary", "[atomic]") {
  const std::string dir = temp_dir("nocommit");
  const std::string path = dir + "/out.txt";
  write_file_atomic(path, "old\n");
  {
    AtomicFile f(path);
    f.stream() << "new, but never committed\n";
    f.stream().flush();
    CHECK(fs::exists(f.temp_path()));
  }
  CHECK(read_all(path) == "old\n");
  CHECK(names_in(dir) == std::set<std::string>{"out.txt"});
  try {
    AtomicFile f(path);
    f.stream() << "half";
    throw DataError("failed half-way");
  } catch (const DataError&) {
  }
  CHECK(read_all(path) == "old\n");
  CHECK(names_in(dir) == std::set<std::string>{"out.txt"});
  {
    AtomicFile f(dir + "/fresh.txt");  // no previous file: nothing appears
  }
  CHECK(names_in(dir) == std::set<std::string>{"out.txt"});
  fs::remove_all(dir);
}

TEST_CASE("a writer killed before commit leaves the previous checkpoint loadable", "[atomic]") {
  const std::string dir = temp_dir("killed");
  const std::string path = dir + "/10.ckpt";
  write_safetensors(path, {{"model.w", {2, 3}, {1, 2, 3, 4, 5, 6}}}, {{"momp", "{}"}});
  in_killed_child([&] {
    AtomicFile f(path);
    const std::string junk(1 << 20, '\x7f');
    f.stream().write(junk.data(), std::streamsize(junk.size()));
    f.stream().flush();
    die_now();
  });
  SafetensorsFile file(path);
  CHECK(file.read("model.w") == std::vector<float>{1, 2, 3, 4, 5, 6});
  // The killed writer's temporary file is what it leaves; the next save is unaffected.
  CHECK(names_in(dir).size() == 2);
  write_safetensors(path, {{"model.w", {1}, {7}}}, {});
  CHECK(SafetensorsFile(path).read("model.w") == std::vector<float>{7});
  fs::remove_all(dir);
}

TEST_CASE("an output lock refuses a second writer, naming the output and the holder", "[atomic]") {
  const std::string dir = temp_dir("lock");
  const std::string out = dir + "/corpus";
  {
    OutputLock first(out, "momp test-writer");
    CHECK(first.lock_path() == out + ".lock");
    const std::string msg = output_error([&] { OutputLock second(out, "momp other"); });
    CHECK(contains(msg, out));
    CHECK(contains(msg, "pid " + std::to_string(::getpid())));
    CHECK(contains(msg, "momp test-writer"));
  }
  CHECK_FALSE(fs::exists(out + ".lock"));  // released and removed
  CHECK_NOTHROW(OutputLock(out, "momp again"));

  // Another process holds it; once that process is killed, the lock is free again.
  int ready[2];
  REQUIRE(::pipe(ready) == 0);
  const pid_t pid = ::fork();
  REQUIRE(pid >= 0);
  if (pid == 0) {
    ::close(ready[0]);
    try {
      OutputLock held(out, "momp child");
      (void)!::write(ready[1], "x", 1);
      ::pause();
    } catch (...) {
    }
    ::_exit(1);
  }
  ::close(ready[1]);
  char c = 0;
  REQUIRE(::read(ready[0], &c, 1) == 1);
  ::close(ready[0]);
  const std::string msg = output_error([&] { OutputLock mine(out, "momp parent"); });
  CHECK(contains(msg, "pid " + std::to_string(pid) + ": momp child"));
  ::kill(pid, SIGKILL);
  int status = 0;
  REQUIRE(::waitpid(pid, &status, 0) == pid);
  CHECK_NOTHROW(OutputLock(out, "momp after the kill"));
  fs::remove_all(dir);
}

TEST_CASE("a one-shot output directory is replaced whole on commit", "[atomic]") {
  const std::string dir = temp_dir("oneshot");
  const std::string out = dir + "/corpus";
  {
    OneShotOutputDir o(out, false, "test");
    write_file_atomic(o.path("a.txt"), "a1");
    write_file_atomic(o.path("b.txt"), "b1");
    CHECK_FALSE(fs::exists(out));  // nothing visible before commit
    o.commit();
  }
  CHECK(names_in(out) == std::set<std::string>{kOutputMarker, "a.txt", "b.txt"});
  {
    OneShotOutputDir o(out, false, "test");   // our own output: no --force needed
    std::ofstream(o.path("c.txt")) << "c2";   // a plain writer: commit fsyncs it too
    CHECK(read_all(out + "/a.txt") == "a1");  // the old output stays whole until commit
    o.commit();
  }
  CHECK(names_in(out) == std::set<std::string>{kOutputMarker, "c.txt"});
  CHECK(read_all(out + "/c.txt") == "c2");
  CHECK(names_in(dir) == std::set<std::string>{"corpus"});  // no staging, old copy or lock
  fs::remove_all(dir);
}

TEST_CASE("a one-shot output directory without commit leaves nothing behind", "[atomic]") {
  const std::string dir = temp_dir("oneshot-abort");
  const std::string out = dir + "/corpus";
  {
    OneShotOutputDir o(out, false, "test");
    write_file_atomic(o.path("a.txt"), "partial");
  }
  CHECK(names_in(dir).empty());
  {
    OneShotOutputDir o(out, false, "test");
    write_file_atomic(o.path("a.txt"), "whole");
    o.commit();
  }
  try {
    OneShotOutputDir o(out, false, "test");
    write_file_atomic(o.path("a.txt"), "half of a new one");
    throw DataError("the writer failed half-way");
  } catch (const DataError&) {
  }
  CHECK(read_all(out + "/a.txt") == "whole");
  CHECK(names_in(dir) == std::set<std::string>{"corpus"});
  fs::remove_all(dir);
}

TEST_CASE("a one-shot output directory refuses a foreign non-empty directory unless forced", "[atomic]") {
  const std::string dir = temp_dir("oneshot-foreign");
  const std::string out = dir + "/corpus";
  fs::create_directories(out);
  CHECK_NOTHROW(OneShotOutputDir(out, false, "test"));  // empty: fine
  std::ofstream(out + "/notes.txt") << "mine";
  std::string msg = output_error([&] { OneShotOutputDir o(out, false, "test"); });
  CHECK(contains(msg, out));
  CHECK(contains(msg, "notes.txt"));
  CHECK(contains(msg, "--force"));
  CHECK(read_all(out + "/notes.txt") == "mine");
  CHECK(names_in(dir) == std::set<std::string>{"corpus"});  // refused before any staging
  {
    OneShotOutputDir o(out, true, "test");
    write_file_atomic(o.path("a.txt"), "a");
    o.commit();
  }
  CHECK(names_in(out) == std::set<std::string>{kOutputMarker, "a.txt"});
  // Another kind's output is foreign too.
  msg = output_error([&] { OneShotOutputDir o(out, false, "other"); });
  CHECK(contains(msg, "'test' output"));
  // A plain file where the directory should be.
  std::ofstream(dir + "/file") << "x";
  CHECK(contains(output_error([&] { OneShotOutputDir o(dir + "/file", false, "test"); }), "not a directory"));
  {
    OneShotOutputDir o(dir + "/file", true, "test");
    o.commit();
  }
  CHECK(fs::is_directory(dir + "/file"));
  // Never the current directory or one holding it, forced or not.
  CHECK(contains(output_error([] { OneShotOutputDir o(".", true, "test"); }), "current directory"));
  CHECK(contains(
      output_error([] { OneShotOutputDir o(fs::current_path().parent_path().string(), true, "test"); }),
      "current directory"));
  fs::remove_all(dir);
}

TEST_CASE("one-shot output directories: one writer at a time, killed writers swept", "[atomic]") {
  const std::string dir = temp_dir("oneshot-lock");
  const std::string out = dir + "/corpus";
  {
    OneShotOutputDir o(out, false, "test");
    write_file_atomic(o.path("a.txt"), "old");
    o.commit();
  }
  {
    OneShotOutputDir first(out, false, "test");
    const std::string msg = output_error([&] { OneShotOutputDir second(out, true, "test"); });
    CHECK(contains(msg, out));
    CHECK(contains(msg, "pid " + std::to_string(::getpid()) + ": momp test"));
  }
  // A writer killed half-way: the old output is untouched; its staging directory stays until
  // the next writer (holding the lock, so it knows it is stale) removes it.
  in_killed_child([&] {
    OneShotOutputDir o(out, false, "test");
    write_file_atomic(o.path("a.txt"), "new, never committed");
    die_now();
  });
  CHECK(read_all(out + "/a.txt") == "old");
  // corpus, the dead writer's staging directory, and its lock file (unlocked: the lock died
  // with the process).
  CHECK(names_in(dir).size() == 3);
  {
    OneShotOutputDir o(out, false, "test");
    const std::string mine = "corpus.tmp." + std::to_string(::getpid());
    CHECK(names_in(dir) == std::set<std::string>{"corpus", "corpus.lock", mine});
    o.commit();
  }
  CHECK(names_in(dir) == std::set<std::string>{"corpus"});
  fs::remove_all(dir);
}

TEST_CASE("a run directory is locked, reopened when ours, refused when foreign", "[atomic]") {
  const std::string dir = temp_dir("run");
  const std::string run = dir + "/run1";
  {
    RunDir r(run, false);
    CHECK_FALSE(r.reopened());
    r.open();
    r.write_file("config.yaml", "a: 1\n");
    r.write_file("ckpt/10.ckpt", "weights");
    r.write_file("config.yaml", "a: 2\n");  // replaced whole
    CHECK(contains(output_error([&] { RunDir again(run, true); }), "momp run"));
    CHECK(names_in(run) == std::set<std::string>{kOutputMarker, "config.yaml", "ckpt"});
  }
  {
    // Ours: reopened as it is; a killed writer's temporary file is swept.
    std::ofstream(run + "/config.yaml.tmp.99999.0") << "stale";
    RunDir r(run, false);
    CHECK(r.reopened());
    r.open();
    CHECK(read_all(r.file("config.yaml")) == "a: 2\n");
    CHECK_FALSE(fs::exists(run + "/config.yaml.tmp.99999.0"));
  }
  {
    // Checked and locked, but never opened (the caller refused): nothing is emptied or made,
    // not even the parent directories the lock needed.
    RunDir kept(run, true);
    CHECK(contains(output_error([&] { RunDir again(run, false); }), "momp run"));
    RunDir fresh(dir + "/new/deeper/run2", false);
    CHECK(fs::exists(dir + "/new/deeper/run2.lock"));
  }
  CHECK(names_in(run) == std::set<std::string>{kOutputMarker, "config.yaml", "ckpt"});
  CHECK(names_in(dir) == std::set<std::string>{"run1"});
  {
    RunDir r(run, true);  // overwrite: a fresh run
    CHECK_FALSE(r.reopened());
    r.open();
    CHECK(names_in(run) == std::set<std::string>{kOutputMarker});
  }
  const std::string foreign = dir + "/mine";
  fs::create_directories(foreign);
  std::ofstream(foreign + "/thesis.tex") << "do not lose";
  const std::string msg = output_error([&] { RunDir r(foreign, false); });
  CHECK(contains(msg, "thesis.tex"));
  CHECK(contains(msg, "--overwrite"));
  CHECK(read_all(foreign + "/thesis.tex") == "do not lose");
  {
    RunDir r(foreign, true);
    r.open();
    CHECK(names_in(foreign) == std::set<std::string>{kOutputMarker});
  }
  CHECK(contains(output_error([] { RunDir r(".", true); }), "current directory"));
  fs::remove_all(dir);
}
