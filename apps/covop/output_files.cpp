// All-or-nothing output: temporary files and staging folders, their removal when covop is
// interrupted, and the checks that an output location is writable before any work.
#include <unistd.h>

#include <atomic>
#include <cerrno>
#include <csignal>
#include <cstdio>
#include <cstring>
#include <exception>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <map>
#include <mutex>
#include <pthread.h>
#include <set>
#include <string>
#include <thread>

#include <fcntl.h>
#include <sys/stat.h>

#include "cli_common.hpp"
#include "covop/core/errors.hpp"

namespace covop::app {
namespace {

namespace fs = std::filesystem;

struct Staging {
  fs::path folder;  ///< where the files are written meanwhile
  bool fresh;       ///< the final folder did not exist: rename the whole staging folder
  int depth;
};

/// Everything that has to go when covop is interrupted. One mutex: a commit and the
/// interrupt cleanup never interleave, so a folder is either complete or untouched.
std::mutex registry_mutex;
std::map<fs::path, Staging>& stagings() {
  static std::map<fs::path, Staging> map;
  return map;
}
std::set<fs::path>& temporaries() {
  static std::set<fs::path> set;
  return set;
}

fs::path key_of(const fs::path& path) {
  fs::path key = fs::absolute(path).lexically_normal();
  if (!key.has_filename() && key.has_parent_path()) key = key.parent_path();  // "out/" is "out"
  return key;
}

std::string reason(int error) { return std::strerror(error); }

/// Temporaries of covop runs that no longer exist (killed by SIGKILL, power loss):
/// ".NAME.tmp<PID>" files, ".NAME.covop-tmp<PID>" and ".covop-staging-<PID>" folders.
void remove_stale_temporaries(const fs::path& folder) {
  std::error_code error;
  fs::directory_iterator it(folder, error);
  if (error) return;
  for (const auto& entry : it) {
    const std::string name = entry.path().filename().string();
    if (name.empty() || name[0] != '.') continue;
    std::size_t digits = name.size();
    while (digits > 0 && name[digits - 1] >= '0' && name[digits - 1] <= '9') --digits;
    if (digits == name.size() || name.size() - digits > 9) continue;
    const std::string stem = name.substr(0, digits);
    const bool ours = stem.ends_with(".tmp") || stem.ends_with(".covop-tmp") || stem == ".covop-staging-";
    if (!ours) continue;
    const long pid = std::stol(name.substr(digits));
    if (pid <= 0 || pid == ::getpid()) continue;
    if (::kill(static_cast<pid_t>(pid), 0) == 0 || errno != ESRCH) continue;  // alive, or not ours to judge
    std::error_code ignored;
    fs::remove_all(entry.path(), ignored);
  }
}

/// Creates and removes a probe file in `folder`: the one test of writability that also
/// holds for read-only file systems, ACLs and root.
void probe_writable(const fs::path& folder, const std::string& flag, const std::string& shown) {
  const fs::path probe = folder / (".covop-probe" + std::to_string(::getpid()));
  const int fd = ::open(probe.c_str(), O_WRONLY | O_CREAT | O_EXCL | O_CLOEXEC, 0600);
  if (fd < 0) throw InputError(flag, "cannot write into '" + shown + "': " + reason(errno));
  ::close(fd);
  ::unlink(probe.c_str());
}

fs::path parent_or_dot(const fs::path& path) {
  return path.has_parent_path() ? path.parent_path() : fs::path(".");
}

void write_file(const fs::path& target, const std::string& shown, const std::string& text) {
  const fs::path temporary = parent_or_dot(target) /
                             ("." + target.filename().string() + ".tmp" + std::to_string(::getpid()));
  {
    std::lock_guard lock(registry_mutex);
    temporaries().insert(temporary);
  }
  const auto fail = [&](int error) {
    std::error_code ignored;
    fs::remove(temporary, ignored);
    std::lock_guard lock(registry_mutex);
    temporaries().erase(temporary);
    throw InputError("output", "cannot write '" + shown + "': " + reason(error));
  };
  std::FILE* file = std::fopen(temporary.c_str(), "wb");
  if (!file) fail(errno);
  const bool written = std::fwrite(text.data(), 1, text.size(), file) == text.size();
  int error = written ? 0 : errno;
  if (std::fflush(file) != 0 && !error) error = errno;
  if (std::fclose(file) != 0 && !error) error = errno;
  if (!written || error) fail(error ? error : EIO);
  if (std::rename(temporary.c_str(), target.c_str()) != 0) fail(errno);
  std::lock_guard lock(registry_mutex);
  temporaries().erase(temporary);
}

}  // namespace

void check_output_folder(const std::string& path, const std::string& flag) {
  const fs::path dir(path);
  if (path.empty()) throw InputError(flag, "must not be empty");
  std::error_code error;
  if (dir.has_parent_path() && !fs::is_directory(dir.parent_path(), error))
    throw InputError(flag, "parent folder '" + dir.parent_path().string() + "' does not exist");
  if (fs::exists(dir, error) && !fs::is_directory(dir, error))
    throw InputError(flag, "'" + dir.string() + "' exists and is not a folder");
  remove_stale_temporaries(parent_or_dot(dir));  // staging folders of new sets live beside it
  if (fs::is_directory(dir, error)) {
    remove_stale_temporaries(dir);
    probe_writable(dir, flag, dir.string());
  } else {
    probe_writable(parent_or_dot(dir), flag, parent_or_dot(dir).string());
  }
}

void check_output_file(const std::string& path, const std::string& flag) {
  const fs::path target(path);
  if (path.empty()) throw InputError(flag, "must not be empty");
  const fs::path folder = parent_or_dot(target);
  std::error_code error;
  if (!fs::is_directory(folder, error))
    throw InputError(flag, "folder '" + folder.string() + "' does not exist");
  if (fs::is_directory(target, error))
    throw InputError(flag, "'" + target.string() + "' is a folder; give a file name");
  remove_stale_temporaries(folder);
  probe_writable(folder, flag, folder.string());
}

void write_output(const std::optional<std::string>& path, const std::string& raw_text) {
  const std::string text = cli_wording(raw_text);
  if (!path) {
    std::cout << text;
    std::cout.flush();
    if (!std::cout) {
      const int error = errno ? errno : EIO;
      throw InputError("standard output", "cannot write: " + reason(error));
    }
    return;
  }
  const fs::path target(staged_path(*path));
  if (fs::is_directory(target))
    throw InputError("--output", "'" + *path + "' is a folder; give a file name");
  write_file(target, *path, text);
}

std::string staged_path(const std::string& path) {
  std::lock_guard lock(registry_mutex);
  if (stagings().empty()) return path;
  const fs::path key = key_of(path);
  if (const auto it = stagings().find(key); it != stagings().end()) return it->second.folder.string();
  if (const auto it = stagings().find(key.parent_path()); it != stagings().end())
    return (it->second.folder / key.filename()).string();
  return path;
}

OutputFolder::OutputFolder(const std::string& path) : path_(path) {
  const fs::path dir(path);
  const fs::path key = key_of(dir);
  std::lock_guard lock(registry_mutex);
  if (const auto it = stagings().find(key); it != stagings().end()) {
    ++it->second.depth;  // nested: the outermost one commits
    committed_ = true;
    return;
  }
  std::error_code error;
  const bool fresh = !fs::is_directory(dir, error);
  const std::string pid = std::to_string(::getpid());
  const fs::path folder = fresh ? parent_or_dot(key) / ("." + key.filename().string() + ".covop-tmp" + pid)
                                : key / (".covop-staging-" + pid);
  fs::remove_all(folder, error);
  if (!fs::create_directory(folder, error) || error)
    throw InputError("--out", "cannot create a folder beside '" + path + "': " + error.message());
  stagings()[key] = {folder, fresh, 1};
}

void OutputFolder::commit() {
  if (committed_) return;
  committed_ = true;
  const fs::path key = key_of(path_);
  std::lock_guard lock(registry_mutex);
  const auto it = stagings().find(key);
  if (it == stagings().end()) return;
  const Staging staging = it->second;
  stagings().erase(it);
  std::error_code error;
  const auto fail = [&](const std::string& what) {
    std::error_code ignored;
    fs::remove_all(staging.folder, ignored);
    throw InputError("--out", "cannot write into '" + path_ + "': " + what);
  };
  if (staging.fresh && !fs::exists(key, error)) {
    fs::rename(staging.folder, key, error);
    if (error) fail(error.message());
    return;
  }
  // An existing folder keeps the user's other files: move ours in, one rename each.
  for (const auto& entry : fs::directory_iterator(staging.folder, error)) {
    fs::rename(entry.path(), key / entry.path().filename(), error);
    if (error) fail(error.message());
  }
  if (error) fail(error.message());
  fs::remove_all(staging.folder, error);
}

OutputFolder::~OutputFolder() {
  if (committed_) {
    std::lock_guard lock(registry_mutex);
    const auto it = stagings().find(key_of(path_));
    if (it != stagings().end() && it->second.depth > 1) --it->second.depth;
    return;
  }
  std::lock_guard lock(registry_mutex);
  const auto it = stagings().find(key_of(path_));
  if (it == stagings().end()) return;
  std::error_code ignored;
  fs::remove_all(it->second.folder, ignored);
  stagings().erase(it);
}

void install_interrupt_cleanup() {
  static std::once_flag once;
  std::call_once(once, [] {
    sigset_t set;
    sigemptyset(&set);
    sigaddset(&set, SIGINT);
    sigaddset(&set, SIGTERM);
    sigaddset(&set, SIGHUP);
    // Every thread started later (workers, MPI, progress) inherits the mask, so only the
    // cleanup thread ever receives these signals, in ordinary (not handler) context.
    if (pthread_sigmask(SIG_BLOCK, &set, nullptr) != 0) return;
    std::thread([set] {
      int signal = 0;
      if (sigwait(&set, &signal) != 0) return;
      {
        std::lock_guard lock(registry_mutex);  // waits for a commit in progress to finish
        std::error_code ignored;
        for (const auto& file : temporaries()) fs::remove(file, ignored);
        for (const auto& [key, staging] : stagings()) fs::remove_all(staging.folder, ignored);
        temporaries().clear();
        stagings().clear();
        std::signal(signal, SIG_DFL);
        sigset_t one;
        sigemptyset(&one);
        sigaddset(&one, signal);
        pthread_sigmask(SIG_UNBLOCK, &one, nullptr);
        std::raise(signal);
      }
      std::_Exit(128 + signal);
    }).detach();
  });
}

}  // namespace covop::app
