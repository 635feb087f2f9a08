#include <fmt/format.h>
#include <unistd.h>

#include <poll.h>
#include <csignal>
#include <chrono>
#include <cerrno>
#include <cstdlib>
#include <filesystem>
#include <sys/wait.h>

#include "commands.h"
#include "marangoni/config.h"
#include "marangoni/io/archive.h"

namespace marangoni::app {
namespace {

namespace fs = std::filesystem;

// The installed script (share/marangoni), the build tree's copy beside the
// executable, or the source tree's.
std::string find_script(const std::string& name) {
  std::error_code ec;
  const fs::path exe = fs::read_symlink("/proc/self/exe", ec);
  std::vector<fs::path> candidates;
  if (!ec) {
    candidates.push_back(exe.parent_path() / "../share/marangoni" / name);
    candidates.push_back(exe.parent_path() / name);
  }
  candidates.push_back(fs::path(MARANGONI_SOURCE_DIR) / "app" / name);
  for (const auto& c : candidates)
    if (fs::exists(c)) return fs::weakly_canonical(c).string();
  return "";
}

}  // namespace

int run_python_script(const std::string& name, const std::vector<std::string>& args) {
  const std::string script = find_script(name);
  if (script.empty()) {
    fmt::print(stderr, "marangoni: {} is not installed beside marangoni\n", name);
    return kExitFailure;
  }
  const char* env = std::getenv("MARANGONI_PYTHON");
  const std::string python = env && *env ? env : "/usr/bin/python3";
  std::vector<std::string> argv_storage{python, script};
  argv_storage.insert(argv_storage.end(), args.begin(), args.end());
  std::vector<char*> argv;
  for (auto& a : argv_storage) argv.push_back(a.data());
  argv.push_back(nullptr);
  // fork/exec rather than system(): no shell sees the file names.
  const pid_t pid = fork();
  if (pid < 0) {
    fmt::print(stderr, "marangoni: cannot start {}\n", python);
    return kExitFailure;
  }
  if (pid == 0) {
    execv(python.c_str(), argv.data());
    fmt::print(stderr, "marangoni: cannot run {} (install python3-matplotlib python3-h5py)\n", python);
    _exit(127);
  }
  int status = 0;
  while (waitpid(pid, &status, 0) < 0 && errno == EINTR) {
  }
  if (!WIFEXITED(status) || WEXITSTATUS(status) != 0) {
    fmt::print(stderr, "marangoni: {} failed\n", name);
    return kExitFailure;
  }
  return kExitOk;
}

// Reads and validates the archive in a child process: libhdf5 1.10 itself
// crashes on some corrupt files (tests/fuzz/crashes/), and a crash there must
// be a refusal here. True when the archive is valid; else *error says why.
bool check_archive(const std::string& path, std::string* error) {
  int fds[2];
  if (pipe(fds) != 0) {
    *error = "cannot create a pipe";
    return false;
  }
  signal(SIGCHLD, SIG_DFL);  // waitpid must see the child's status
  const pid_t pid = fork();
  if (pid < 0) {
    close(fds[0]);
    close(fds[1]);
    *error = "cannot fork";
    return false;
  }
  if (pid == 0) {
    close(fds[0]);
    io::Archive archive;
    std::string why;
    bool ok = io::read_archive(path, &archive, &why);
    if (ok && !io::validate_archive(archive, &why)) {
      ok = false;
      why = path + ": not a valid marangoni archive: " + why;
    }
    if (!ok && write(fds[1], why.data(), why.size()) < 0) _exit(3);
    _exit(ok ? 0 : 2);
  }
  close(fds[1]);
  // At most two minutes: a file that makes libhdf5 loop must not hang plot.
  std::string why;
  char buffer[4096];
  const auto deadline = std::chrono::steady_clock::now() + std::chrono::seconds(120);
  for (;;) {
    const auto left = std::chrono::duration_cast<std::chrono::milliseconds>(deadline - std::chrono::steady_clock::now());
    pollfd p{fds[0], POLLIN, 0};
    const int ready = left.count() > 0 ? poll(&p, 1, int(left.count())) : 0;
    if (ready < 0 && errno == EINTR) continue;
    if (ready <= 0) {
      kill(pid, SIGKILL);
      why = path + ": reading it took over two minutes; the file is corrupt";
      break;
    }
    const ssize_t got = read(fds[0], buffer, sizeof buffer);
    if (got < 0 && errno == EINTR) continue;
    if (got <= 0) break;
    why.append(buffer, std::size_t(got));
  }
  close(fds[0]);
  int status = 0;
  while (waitpid(pid, &status, 0) < 0) {
    if (errno != EINTR) {
      *error = path + ": cannot tell how reading it ended";
      return false;
    }
  }
  if (WIFSIGNALED(status)) {
    *error = fmt::format("{}: the HDF5 library crashed reading it (signal {}): the file is corrupt",
                         path, WTERMSIG(status));
    return false;
  }
  if (!WIFEXITED(status) || WEXITSTATUS(status) != 0) {
    *error = why.empty() ? path + ": cannot read the archive" : why;
    return false;
  }
  return true;
}

int run_plot(const PlotArgs& args) {
  std::string error;
  if (!check_archive(args.archive, &error)) {
    fmt::print(stderr, "marangoni plot: {}\n", error);
    return kExitBadInput;
  }
  std::string out = args.output_dir;
  if (out.empty()) {
    const fs::path a(args.archive);
    out = (a.parent_path() / (a.stem().string() + "_plots")).string();
  }
  std::error_code ec;
  if (fs::exists(out, ec) && !fs::is_directory(out, ec)) {
    fmt::print(stderr, "marangoni plot: --output-dir {}: exists and is not a folder\n", out);
    return kExitBadInput;
  }
  // The figures go into a fresh folder beside `out` and move in only when all
  // are written: a failure leaves nothing half written.
  const bool existed = fs::exists(out, ec);
  // Inside `out`, so that the moves are renames within one file system.
  const fs::path staging = fs::path(out) / fmt::format(".partial-{}", getpid());
  fs::remove_all(staging, ec);
  if (!fs::create_directories(staging, ec)) {
    fmt::print(stderr, "marangoni plot: --output-dir {}: cannot create {}: {}\n", out, staging.string(),
               ec.message());
    return kExitBadInput;
  }
  const int rc = run_python_script("plot_archive.py", {"--output-dir", staging.string(), "--final-dir", out, "--", args.archive});
  if (rc != kExitOk) {
    fs::remove_all(staging, ec);
    if (!existed) fs::remove(out, ec);  // nothing half written
    return rc;
  }
  for (const auto& entry : fs::directory_iterator(staging, ec)) {
    std::error_code moved;
    fs::rename(entry.path(), fs::path(out) / entry.path().filename(), moved);
    if (moved) {  // keep what is staged, say where
      fmt::print(stderr, "marangoni plot: --output-dir {}: cannot move {} into place: {}; the figures are in {}\n",
                 out, entry.path().filename().string(), moved.message(), staging.string());
      return kExitFailure;
    }
  }
  fs::remove_all(staging, ec);
  return kExitOk;
}

}  // namespace marangoni::app
