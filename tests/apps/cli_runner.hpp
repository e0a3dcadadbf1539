#pragma once
// Running the `covop` executable from a test as a user would (no shell involved), with
// stdout, stderr and the exit code captured, plus the JSON comparison helpers the CLI
// tests share. Every run's stdout is checked for NaN: the CLI must never print one as
// an answer. Used by test_cli.cpp and test_cli_region.cpp.
#include <gtest/gtest.h>

#include <fcntl.h>
#include <spawn.h>
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <cctype>
#include <cerrno>
#include <chrono>
#include <csignal>
#include <cmath>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <iomanip>
#include <regex>
#include <set>
#include <sstream>
#include <string>
#include <thread>
#include <vector>

#include <nlohmann/json.hpp>

extern char** environ;

namespace covop::cli_test {

namespace fs = std::filesystem;
using nlohmann::json;

inline const std::string kExamples = COVOP_EXAMPLES_DIR;
inline std::string Example(const std::string& name) { return kExamples + "/" + name; }

/// |actual - expected| <= tolerance * max(1, |expected|).
inline ::testing::AssertionResult Near(const json& actual, double expected, double tolerance) {
  if (!actual.is_number()) return ::testing::AssertionFailure() << "not a number: " << actual.dump();
  const double value = actual.get<double>();
  const double bound = tolerance * std::max(1.0, std::abs(expected));
  if (std::abs(value - expected) <= bound) return ::testing::AssertionSuccess();
  return ::testing::AssertionFailure() << std::setprecision(17) << value << " differs from "
                                       << expected << " by " << std::abs(value - expected)
                                       << " > " << bound;
}

/// A JSON array of rows matching `expected` entrywise.
inline ::testing::AssertionResult NearMatrix(const json& actual,
                                             const std::vector<std::vector<double>>& expected,
                                             double tolerance) {
  if (!actual.is_array() || actual.size() != expected.size())
    return ::testing::AssertionFailure() << "expected " << expected.size() << " rows, got " << actual.dump();
  for (std::size_t i = 0; i < expected.size(); ++i) {
    if (!actual[i].is_array() || actual[i].size() != expected[i].size())
      return ::testing::AssertionFailure() << "row " << i << " has the wrong shape: " << actual.dump();
    for (std::size_t j = 0; j < expected[i].size(); ++j) {
      auto entry = Near(actual[i][j], expected[i][j], tolerance);
      if (!entry) return entry << " at (" << i << ", " << j << ")";
    }
  }
  return ::testing::AssertionSuccess();
}

/// "nan" as a word (any case): catches "nan", "-nan", "NaN", but not "provenance".
inline bool ContainsNan(const std::string& text) {
  static const std::regex kNan("(^|[^A-Za-z])nan([^A-Za-z]|$)", std::regex::icase);
  return std::regex_search(text, kNan);
}

struct RunResult {
  int exit_code = -1;
  std::string out;
  std::string err;
  std::string command;  ///< for failure messages
};

inline std::string ReadFile(const fs::path& path) {
  std::ifstream in(path, std::ios::binary);
  std::ostringstream text;
  text << in.rdbuf();
  return text.str();
}

/// The {"error": {...}} object on one line of stderr, or null.
inline json ErrorObject(const std::string& err) {
  std::istringstream lines(err);
  for (std::string line; std::getline(lines, line);) {
    if (line.empty() || line.front() != '{') continue;
    const json parsed = json::parse(line, nullptr, /*allow_exceptions=*/false);
    if (parsed.is_object() && parsed.contains("error")) return parsed;
  }
  return nullptr;
}

/// Each test runs in a fresh folder: work/ holds the spec files it writes and the files
/// covop writes; capture/ holds covop's stdout and stderr (kept out of work/ so that a
/// listing of work/ shows exactly what covop left there).
class CliFixture : public ::testing::Test {
 protected:
  void SetUp() override {
    const auto* info = ::testing::UnitTest::GetInstance()->current_test_info();
    std::string name = std::string(info->test_suite_name()) + "_" + info->name();
    std::replace_if(name.begin(), name.end(), [](char c) { return !std::isalnum(static_cast<unsigned char>(c)); }, '_');
    root_ = fs::path(::testing::TempDir()) / ("covop_cli_" + name + "_" + std::to_string(::getpid()));
    fs::remove_all(root_);
    work_ = root_ / "work";
    capture_ = root_ / "capture";
    fs::create_directories(work_);
    fs::create_directories(capture_);
  }
  void TearDown() override {
    std::error_code ignored;
    fs::remove_all(root_, ignored);
  }

  /// Runs covop with `args` (no shell involved), stdin from /dev/null.
  RunResult Run(const std::vector<std::string>& args) { return RunProgram(COVOP_BINARY, args); }

  /// Runs `program` (a path) with `args`, as Run does for covop (e.g. mpirun). With a
  /// positive `timeout_seconds` the program is killed after that long (a hang fails the
  /// test instead of stalling the suite) and *timed_out says so; stdout is NaN-checked
  /// only when the run finished.
  RunResult RunProgram(const std::string& program, const std::vector<std::string>& args,
                       double timeout_seconds = 0, bool* timed_out = nullptr) {
    RunResult result;
    result.command = fs::path(program).filename().string();
    for (const auto& a : args) result.command += " " + a;
    const std::string out_path = (capture_ / "stdout").string();
    const std::string err_path = (capture_ / "stderr").string();

    std::vector<std::string> storage{program};
    storage.insert(storage.end(), args.begin(), args.end());
    std::vector<char*> argv;
    for (auto& s : storage) argv.push_back(s.data());
    argv.push_back(nullptr);

    posix_spawn_file_actions_t actions;
    posix_spawn_file_actions_init(&actions);
    posix_spawn_file_actions_addopen(&actions, 0, "/dev/null", O_RDONLY, 0);
    posix_spawn_file_actions_addopen(&actions, 1, out_path.c_str(), O_WRONLY | O_CREAT | O_TRUNC, 0644);
    posix_spawn_file_actions_addopen(&actions, 2, err_path.c_str(), O_WRONLY | O_CREAT | O_TRUNC, 0644);
    pid_t pid = 0;
    const int spawned = posix_spawn(&pid, argv[0], &actions, nullptr, argv.data(), environ);
    posix_spawn_file_actions_destroy(&actions);
    if (spawned != 0) {
      ADD_FAILURE() << "posix_spawn(" << program << ") failed: " << std::strerror(spawned);
      return result;
    }
    int status = 0;
    bool killed = false;
    if (timeout_seconds > 0) {
      const auto deadline = std::chrono::steady_clock::now() + std::chrono::duration<double>(timeout_seconds);
      while (true) {
        const pid_t done = ::waitpid(pid, &status, WNOHANG);
        if (done == pid || (done < 0 && errno != EINTR)) break;
        if (std::chrono::steady_clock::now() > deadline) {
          killed = true;
          ::kill(pid, SIGKILL);  // our own child, by its id
          while (::waitpid(pid, &status, 0) < 0 && errno == EINTR) {
          }
          break;
        }
        std::this_thread::sleep_for(std::chrono::milliseconds(20));
      }
    } else {
      while (::waitpid(pid, &status, 0) < 0 && errno == EINTR) {
      }
    }
    if (timed_out) *timed_out = killed;
    result.exit_code = WIFEXITED(status) ? WEXITSTATUS(status) : 128 + WTERMSIG(status);
    result.out = ReadFile(out_path);
    result.err = ReadFile(err_path);
    if (!killed) {
      EXPECT_FALSE(ContainsNan(result.out)) << result.command << " printed NaN:\n" << result.out;
    }
    return result;
  }

  /// Runs covop, expects exit 0 and JSON on stdout, returns it parsed.
  json RunJson(const std::vector<std::string>& args) {
    const RunResult r = Run(args);
    EXPECT_EQ(r.exit_code, 0) << r.command << "\nstderr: " << r.err;
    try {
      return json::parse(r.out);
    } catch (const json::exception& e) {
      ADD_FAILURE() << r.command << ": stdout is not JSON (" << e.what() << "):\n" << r.out;
      return json();
    }
  }

  /// Writes `text` to work/<name> and returns its path.
  std::string WriteSpec(const std::string& name, const std::string& text) {
    const fs::path path = work_ / name;
    std::ofstream(path, std::ios::binary) << text;
    return path.string();
  }

  /// The names in work/, hidden files included.
  std::set<std::string> WorkFiles() const {
    std::set<std::string> names;
    for (const auto& entry : fs::directory_iterator(work_)) names.insert(entry.path().filename().string());
    return names;
  }

  fs::path root_, work_, capture_;
};

}  // namespace covop::cli_test
