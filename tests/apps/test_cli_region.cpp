// End-to-end tests of the commands: the Markov part of `covop analyze`,
// `covop region`, `covop curves` and `covop bench region`, run as a user would run them
// (apps/cli_runner.hpp). Reference numbers carry their provenance: published
// reference values, a closed form, or a dense Kronecker computation done here,
// independent of covop's libraries. Every plot file is checked to exist, to be a valid
// PNG/SVG, and its data file to match the numbers.
#include <gtest/gtest.h>

#include <Eigen/Dense>
#include <Eigen/Eigenvalues>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <limits>
#include <optional>
#include <set>
#include <sstream>
#include <string>
#include <utility>
#include <vector>

#include <nlohmann/json.hpp>

#include "apps/cli_runner.hpp"
#include "support/tolerances.hpp"

using covop::testing::kAreaSum;
using covop::testing::kBoundaryP;
using covop::testing::kBoundaryRho;
using covop::testing::kClosedForm;
using covop::testing::kCsvDigits;
using covop::testing::kDenseEigen;
using covop::testing::kKronecker;
using covop::testing::kLookup;
using covop::testing::kQuoted12Digits;

namespace covop {
namespace {

namespace fs = std::filesystem;
using nlohmann::json;
using cli_test::CliFixture;
using cli_test::ErrorObject;
using cli_test::Example;
using cli_test::Near;
using cli_test::NearMatrix;
using cli_test::ReadFile;
using cli_test::RunResult;

constexpr double kEps = std::numeric_limits<double>::epsilon();

// The paper's scalar loop (paper-*-scalar*.json): alpha = 3.3, b = 1, l = 2.9, c = 0.4.
constexpr double kAlpha = 3.3;
constexpr double kAlpha2 = kAlpha * kAlpha;
constexpr double kClosed2 = 0.4 * 0.4;
/// Theorems 13/16 for the scalar loop: (1 - c^2) / (alpha^2 - 1) = 0.84 / 9.89.
constexpr double kPaperRatio = 0.84 / 9.89;

// ---- small helpers --------------------------------------------------------------------

struct Csv {
  std::string header;
  std::vector<std::vector<std::string>> rows;  ///< cells as text ("" for an empty cell)
};

Csv ReadCsv(const fs::path& path) {
  Csv csv;
  std::istringstream lines(ReadFile(path));
  std::getline(lines, csv.header);
  for (std::string line; std::getline(lines, line);) {
    if (line.empty()) continue;
    std::vector<std::string> cells;
    std::size_t start = 0;
    while (true) {
      const std::size_t comma = line.find(',', start);
      cells.push_back(line.substr(start, comma == std::string::npos ? std::string::npos : comma - start));
      if (comma == std::string::npos) break;
      start = comma + 1;
    }
    csv.rows.push_back(cells);
  }
  return csv;
}

double Number(const std::string& cell) {
  std::size_t used = 0;
  const double v = std::stod(cell, &used);
  EXPECT_EQ(used, cell.size()) << "not a number: '" << cell << "'";
  return v;
}

/// |a - b| <= tolerance * max(1, |b|), for plain doubles.
::testing::AssertionResult NearValue(double actual, double expected, double tolerance) {
  return Near(json(actual), expected, tolerance);
}

bool GnuplotOnPath() {
  const char* path = std::getenv("PATH");
  if (!path) return false;
  std::istringstream dirs(path);
  for (std::string dir; std::getline(dirs, dir, ':');) {
    std::error_code ec;
    const fs::path candidate = fs::path(dir.empty() ? "." : dir) / "gnuplot";
    if (fs::is_regular_file(candidate, ec) && ::access(candidate.c_str(), X_OK) == 0) return true;
  }
  return false;
}

/// A PNG: the 8-byte signature, an IHDR chunk first with non-zero width and height, and
/// more than 1 kB (an empty or truncated plot is smaller).
::testing::AssertionResult ValidPng(const fs::path& path) {
  if (!fs::is_regular_file(path)) return ::testing::AssertionFailure() << path << " missing";
  const std::string bytes = ReadFile(path);
  static const std::string kSignature("\x89PNG\r\n\x1a\n", 8);
  if (bytes.size() <= 1024) return ::testing::AssertionFailure() << path << " has only " << bytes.size() << " bytes";
  if (bytes.compare(0, 8, kSignature) != 0) return ::testing::AssertionFailure() << path << ": no PNG signature";
  if (bytes.compare(12, 4, "IHDR") != 0) return ::testing::AssertionFailure() << path << ": first chunk is not IHDR";
  auto be32 = [&](std::size_t at) {
    return (std::uint32_t(std::uint8_t(bytes[at])) << 24) | (std::uint32_t(std::uint8_t(bytes[at + 1])) << 16) |
           (std::uint32_t(std::uint8_t(bytes[at + 2])) << 8) | std::uint32_t(std::uint8_t(bytes[at + 3]));
  };
  if (be32(16) == 0 || be32(20) == 0) return ::testing::AssertionFailure() << path << ": zero width or height";
  return ::testing::AssertionSuccess();
}

/// An SVG: an <svg element, closed, and more than 1 kB.
::testing::AssertionResult ValidSvg(const fs::path& path) {
  if (!fs::is_regular_file(path)) return ::testing::AssertionFailure() << path << " missing";
  const std::string text = ReadFile(path);
  if (text.size() <= 1024) return ::testing::AssertionFailure() << path << " has only " << text.size() << " bytes";
  const std::size_t open = text.find("<svg"), close = text.rfind("</svg>");
  if (open == std::string::npos || close == std::string::npos || close < open)
    return ::testing::AssertionFailure() << path << ": no <svg ...> ... </svg>";
  return ::testing::AssertionSuccess();
}

/// Checks NAME.png and NAME.svg in `dir`, or, where gnuplot is missing, that NAME.gp was
/// written and the report says how to render it; returns false in that case.
bool CheckPlots(const fs::path& dir, const std::vector<std::string>& names, const std::string& report) {
  if (!GnuplotOnPath()) {
    for (const auto& name : names) EXPECT_TRUE(fs::is_regular_file(dir / (name + ".gp"))) << name;
    EXPECT_NE(report.find("gnuplot"), std::string::npos) << report;
    return false;
  }
  for (const auto& name : names) {
    EXPECT_TRUE(ValidPng(dir / (name + ".png")));
    EXPECT_TRUE(ValidSvg(dir / (name + ".svg")));
  }
  return true;
}

Eigen::MatrixXd ToMatrix(const json& rows) {
  if (rows.is_number()) return Eigen::MatrixXd::Constant(1, 1, rows.get<double>());
  Eigen::MatrixXd M(rows.size(), rows[0].size());
  for (std::size_t i = 0; i < rows.size(); ++i)
    for (std::size_t j = 0; j < rows[i].size(); ++j) M(i, j) = rows[i][j].get<double>();
  return M;
}

std::vector<std::vector<double>> ToRows(const Eigen::MatrixXd& M) {
  std::vector<std::vector<double>> rows(M.rows(), std::vector<double>(M.cols()));
  for (int i = 0; i < M.rows(); ++i)
    for (int j = 0; j < M.cols(); ++j) rows[i][j] = M(i, j);
  return rows;
}

Eigen::MatrixXd Kron(const Eigen::MatrixXd& X, const Eigen::MatrixXd& Y) {
  Eigen::MatrixXd K(X.rows() * Y.rows(), X.cols() * Y.cols());
  for (int i = 0; i < X.rows(); ++i)
    for (int j = 0; j < X.cols(); ++j) K.block(i * Y.rows(), j * Y.cols(), Y.rows(), Y.cols()) = X(i, j) * Y;
  return K;
}

/// The Markov jump second moments by brute force (docs/theory.md §2.2), independent of covop:
/// vec Q_j = sum_i T_ij (F_i (x) F_i) vec Q_i + pi_j vec W with T = [[1-p, p], [q, 1-q]],
/// F_ON = A - BL, F_OFF = A, pi = (q, p) / (p + q); one dense 2n^2 x 2n^2 solve.
struct KroneckerMarkov {
  double rho = 0;
  Eigen::MatrixXd closed, open, total;
};
KroneckerMarkov DenseMarkov(const Eigen::MatrixXd& A, const Eigen::MatrixXd& B, const Eigen::MatrixXd& L,
                            const Eigen::MatrixXd& W, double p, double q) {
  const int n = static_cast<int>(A.rows()), d = n * n;
  const Eigen::MatrixXd F[2] = {A - B * L, A};
  const double T[2][2] = {{1 - p, p}, {q, 1 - q}};
  Eigen::MatrixXd K = Eigen::MatrixXd::Zero(2 * d, 2 * d);
  for (int j = 0; j < 2; ++j)
    for (int i = 0; i < 2; ++i) K.block(j * d, i * d, d, d) = T[i][j] * Kron(F[i], F[i]);
  KroneckerMarkov out;
  out.rho = K.eigenvalues().cwiseAbs().maxCoeff();
  const double pi[2] = {q / (p + q), p / (p + q)};
  const Eigen::VectorXd w = Eigen::Map<const Eigen::VectorXd>(W.data(), d);
  Eigen::VectorXd rhs(2 * d);
  rhs << pi[0] * w, pi[1] * w;
  const Eigen::VectorXd x = (Eigen::MatrixXd::Identity(2 * d, 2 * d) - K).fullPivLu().solve(rhs);
  out.closed = Eigen::Map<const Eigen::MatrixXd>(x.data(), n, n);
  out.open = Eigen::Map<const Eigen::MatrixXd>(x.data() + d, n, n);
  out.total = out.closed + out.open;
  return out;
}

// ---- analyze: the Markov keys ---------------------------------------------------------

class CliMarkov : public CliFixture {
 protected:
  /// Analyses `spec` (with extra flags) and checks its Markov covariances against the
  /// dense Kronecker computation from the plant in `plant_json` and the CLI's gain.
  void ExpectMatchesKronecker(const json& report, const json& plant_json) {
    const json& m = report["markov"];
    const Eigen::MatrixXd A = ToMatrix(plant_json["A"]), B = ToMatrix(plant_json["B"]);
    const Eigen::MatrixXd W = ToMatrix(plant_json["W"]), L = ToMatrix(report["gain"]["L"]);
    const KroneckerMarkov ref = DenseMarkov(A, B, L, W, m["p"].get<double>(), m["q"].get<double>());
    EXPECT_TRUE(Near(m["operator_spectral_radius"], ref.rho, kDenseEigen));
    ASSERT_TRUE(m["steady_state_covariance"].is_array()) << m.dump();
    EXPECT_TRUE(NearMatrix(m["steady_state_covariance"], ToRows(ref.total), kKronecker));
    EXPECT_TRUE(NearMatrix(m["steady_state_covariance_per_mode"]["closed"], ToRows(ref.closed), kKronecker));
    EXPECT_TRUE(NearMatrix(m["steady_state_covariance_per_mode"]["open"], ToRows(ref.open), kKronecker));
  }

  /// closed + open = total entrywise.
  void ExpectModesSumToTotal(const json& m) {
    const Eigen::MatrixXd closed = ToMatrix(m["steady_state_covariance_per_mode"]["closed"]);
    const Eigen::MatrixXd open = ToMatrix(m["steady_state_covariance_per_mode"]["open"]);
    EXPECT_TRUE(NearMatrix(m["steady_state_covariance"], ToRows(closed + open), kClosedForm));
  }

  std::string PendulumAsMarkov(double p, double q) {
    json spec = json::parse(ReadFile(Example("pendulum-2x2.json")));
    spec["name"] = "pendulum-2x2-markov";
    spec["loss"] = {{"model", "markov"}, {"p", p}, {"q", q}};
    return WriteSpec("pendulum-markov.json", spec.dump(2));
  }
};

TEST_F(CliMarkov, IidChainAgreesWithThePaper) {
  // paper-markov-scalar.json: p = 0.05, q = 0.95, p + q = 1 (i.i.d.): rho = 0.05 * 3.3^2 +
  // 0.95 * 0.4^2 = 0.6965, steady E x^2 = W / (1 - rho) with W = 1.
  const json j = RunJson({"analyze", Example("paper-markov-scalar.json"), "--json"});
  const json& m = j["markov"];
  ASSERT_TRUE(m.is_object()) << j.dump();
  EXPECT_TRUE(Near(m["p"], 0.05, kClosedForm));
  EXPECT_TRUE(Near(m["q"], 0.95, kClosedForm));
  const double rho = 0.05 * kAlpha2 + 0.95 * kClosed2;
  EXPECT_TRUE(Near(m["operator_spectral_radius"], rho, kClosedForm));
  EXPECT_TRUE(Near(m["operator_spectral_radius"], 0.6965, kQuoted12Digits));
  EXPECT_EQ(m["mean_square_stable"], true);
  EXPECT_EQ(m["paper_test_applies"], true);  // ||A - BL||_2 = 0.4 < 1
  EXPECT_EQ(m["paper_mean_square_stable"], true);
  EXPECT_EQ(m["paper_verdict_differs"], false);
  EXPECT_TRUE(Near(m["paper_ratio_bound"], kPaperRatio, kClosedForm));
  EXPECT_TRUE(NearMatrix(m["steady_state_covariance"], {{1.0 / (1.0 - 0.6965)}}, kClosedForm));
  ExpectModesSumToTotal(m);
  // The Kronecker route, with the spec's plant.
  ExpectMatchesKronecker(j, json::parse(ReadFile(Example("paper-markov-scalar.json")))["plant"]);
  // The paper's Lemma 15 covariance is exact for an i.i.d. chain.
  EXPECT_TRUE(NearMatrix(m["paper_steady_state_covariance"], {{1.0 / (1.0 - 0.6965)}}, kClosedForm));
}

TEST_F(CliMarkov, BurstyLossesPaperSaysStableExactSaysUnstable) {
  // paper-markov-scalar-bursty.json: p = 0.05, q = 0.9: exact rho =
  // 1.16630239098, unstable; p/q = 0.0556 < 0.84/9.89 = 0.0849: the paper says stable.
  const std::string spec = Example("paper-markov-scalar-bursty.json");
  const json j = RunJson({"analyze", spec, "--json"});
  const json& m = j["markov"];
  ASSERT_TRUE(m.is_object()) << j.dump();
  EXPECT_TRUE(Near(m["operator_spectral_radius"], 1.16630239098, kQuoted12Digits));
  EXPECT_EQ(m["mean_square_stable"], false);
  EXPECT_TRUE(m["steady_state_covariance"].is_null());
  EXPECT_TRUE(m["steady_state_covariance_per_mode"].is_null());
  EXPECT_EQ(m["paper_test_applies"], true);
  EXPECT_EQ(m["paper_mean_square_stable"], true);
  EXPECT_EQ(m["paper_verdict_differs"], true);
  const RunResult text = Run({"analyze", spec});
  EXPECT_EQ(text.exit_code, 0) << text.err;
  EXPECT_NE(text.out.find("The paper's verdict differs from the exact one"), std::string::npos) << text.out;
  EXPECT_NE(text.out.find("the paper says stable, the loop is NOT mean-square stable"), std::string::npos) << text.out;
}

TEST_F(CliMarkov, OverridesPaperSaysUnstableExactSaysStable) {
  // The same plant at (p, q) = (0.5, 1.0): exact rho = 0.974237657130 (stable),
  // steady E x^2 = 95.4234972678 with W = 1; p/q = 0.5 > 0.0849: the paper says unstable.
  const std::string spec = Example("paper-markov-scalar-bursty.json");
  const json j = RunJson({"analyze", spec, "--p", "0.5", "--q", "1", "--json"});
  const json& m = j["markov"];
  ASSERT_TRUE(m.is_object()) << j.dump();
  EXPECT_TRUE(Near(m["p"], 0.5, kClosedForm));
  EXPECT_TRUE(Near(m["q"], 1.0, kClosedForm));
  EXPECT_TRUE(Near(m["operator_spectral_radius"], 0.974237657130, kQuoted12Digits));
  EXPECT_EQ(m["mean_square_stable"], true);
  EXPECT_TRUE(NearMatrix(m["steady_state_covariance"], {{95.4234972678}}, kQuoted12Digits));
  ExpectModesSumToTotal(m);
  ExpectMatchesKronecker(j, json::parse(ReadFile(spec))["plant"]);
  EXPECT_EQ(m["paper_mean_square_stable"], false);
  EXPECT_EQ(m["paper_verdict_differs"], true);
  const RunResult text = Run({"analyze", spec, "--p", "0.5", "--q", "1"});
  EXPECT_EQ(text.exit_code, 0) << text.err;
  EXPECT_NE(text.out.find("the paper says unstable, the loop is mean-square stable"), std::string::npos) << text.out;
}

TEST_F(CliMarkov, PendulumAsMarkovMatchesDenseKronecker) {
  // Pendulum-2x2.json as Markov with p = 0.1, q = 0.6: exact rho = 0.857187724620.
  const std::string spec = PendulumAsMarkov(0.1, 0.6);
  const json j = RunJson({"analyze", spec, "--json"});
  const json& m = j["markov"];
  ASSERT_TRUE(m.is_object()) << j.dump();
  EXPECT_TRUE(Near(m["operator_spectral_radius"], 0.857187724620, kQuoted12Digits));
  EXPECT_EQ(m["mean_square_stable"], true);
  ExpectMatchesKronecker(j, json::parse(ReadFile(spec))["plant"]);
  ExpectModesSumToTotal(m);
  // ||A - BL||_2 = 1.741887705921 >= 1: the paper certifies nothing.
  EXPECT_EQ(m["paper_test_applies"], false);
  EXPECT_TRUE(m["paper_ratio_bound"].is_null());
  EXPECT_EQ(m["paper_mean_square_stable"], false);
}

TEST_F(CliMarkov, TwoInputThreeByThreeAnalysesWithoutError) {
  const std::string spec = Example("two-input-3x3-markov.json");
  const RunResult text = Run({"analyze", spec});
  EXPECT_EQ(text.exit_code, 0) << text.err;
  const json j = RunJson({"analyze", spec, "--json"});
  const json& m = j["markov"];
  ASSERT_TRUE(m.is_object()) << j.dump();
  for (const char* key : {"p", "q", "operator_spectral_radius", "mean_square_stable", "steady_state_covariance",
                          "steady_state_covariance_per_mode", "paper_test_applies", "paper_ratio_bound",
                          "paper_mean_square_stable"})
    EXPECT_FALSE(m[key].is_null()) << key << " is null in " << m.dump();
  ASSERT_EQ(m["mean_square_stable"], true);
  ExpectMatchesKronecker(j, json::parse(ReadFile(spec))["plant"]);
  ExpectModesSumToTotal(m);
}

TEST_F(CliMarkov, BernoulliSpecHasNullMarkov) {
  for (const char* name : {"paper-bernoulli-scalar.json", "pendulum-2x2.json"}) {
    const json j = RunJson({"analyze", Example(name), "--json"});
    ASSERT_TRUE(j.contains("markov")) << name;
    EXPECT_TRUE(j["markov"].is_null()) << name << ": " << j["markov"].dump();
  }
}

// ---- region: Markov ---------------------------------------------------------------------

class CliRegion : public CliFixture {};

TEST_F(CliRegion, BurstyMarkovGridFiles) {
  const fs::path dir = work_ / "region";
  const RunResult r = Run({"region", Example("paper-markov-scalar-bursty.json"), "--grid", "20", "--out", dir.string()});
  ASSERT_EQ(r.exit_code, 0) << r.command << "\n" << r.err;
  const int N = 20;

  // region.csv: one row per grid point, q-major (region_command.cpp).
  const Csv csv = ReadCsv(dir / "region.csv");
  EXPECT_EQ(csv.header, "p,q,rho,exact_stable,paper_stable");
  ASSERT_EQ(csv.rows.size(), std::size_t(N * N));
  long counts[4] = {0, 0, 0, 0};  // both stable, both unstable, paper only, exact only
  bool found_reference = false;
  for (const auto& row : csv.rows) {
    ASSERT_EQ(row.size(), 5u);
    const double p = Number(row[0]), q = Number(row[1]), rho = Number(row[2]);
    const bool exact = row[3] == "1", paper = row[4] == "1";
    EXPECT_TRUE(row[3] == "0" || row[3] == "1") << row[3];
    // ||A - BL||_2 = 0.4 < 1: the paper's test applies, so every cell holds a verdict.
    EXPECT_TRUE(row[4] == "0" || row[4] == "1") << row[4];
    EXPECT_EQ(exact, rho < 1.0) << "p = " << p << ", q = " << q;
    EXPECT_EQ(paper, p / q < kPaperRatio) << "p = " << p << ", q = " << q;
    ++counts[exact && paper ? 0 : (!exact && !paper ? 1 : (paper ? 2 : 3))];
    if (std::abs(p - 0.05) < kLookup && std::abs(q - 0.9) < kLookup) {
      found_reference = true;
      // Exact rho = 1.16630239098 (unstable), the paper says stable.
      EXPECT_TRUE(NearValue(rho, 1.16630239098, kQuoted12Digits));
      EXPECT_EQ(row[3], "0");
      EXPECT_EQ(row[4], "1");
    }
  }
  EXPECT_TRUE(found_reference) << "no row p = 0.05, q = 0.9";

  // region.json: grid, rho (rows indexed by q, columns by p), boundary, paper line, areas.
  const json doc = json::parse(ReadFile(dir / "region.json"));
  ASSERT_TRUE(doc["grid"]["p"].is_array() && doc["grid"]["q"].is_array()) << doc["grid"].dump();
  ASSERT_EQ(doc["grid"]["p"].size(), std::size_t(N));
  ASSERT_EQ(doc["grid"]["q"].size(), std::size_t(N));
  for (int k = 0; k < N; ++k) {
    EXPECT_TRUE(Near(doc["grid"]["p"][k], double(k + 1) / N, kClosedForm));
    EXPECT_TRUE(Near(doc["grid"]["q"][k], double(k + 1) / N, kClosedForm));
  }
  ASSERT_TRUE(doc["rho"].is_array());
  ASSERT_EQ(doc["rho"].size(), std::size_t(N));
  for (int i = 0; i < N; ++i) {
    ASSERT_EQ(doc["rho"][i].size(), std::size_t(N)) << "row " << i;
    for (int j = 0; j < N; ++j) {
      const auto& row = csv.rows[i * N + j];
      EXPECT_TRUE(Near(doc["grid"]["p"][j], Number(row[0]), kCsvDigits)) << i << ", " << j;
      EXPECT_TRUE(Near(doc["grid"]["q"][i], Number(row[1]), kCsvDigits)) << i << ", " << j;
      EXPECT_TRUE(Near(doc["rho"][i][j], Number(row[2]), kCsvDigits)) << i << ", " << j;
    }
  }
  ASSERT_TRUE(doc["paper_line"].is_object()) << doc["paper_line"].dump();
  EXPECT_TRUE(Near(doc["paper_line"]["ratio"], kPaperRatio, kClosedForm));
  const json& areas = doc["areas"];
  const char* keys[4] = {"both_stable", "both_unstable", "paper_stable_exact_unstable", "paper_unstable_exact_stable"};
  double sum = 0;
  for (int k = 0; k < 4; ++k) {
    ASSERT_TRUE(areas[keys[k]].is_number()) << keys[k] << " in " << areas.dump();
    EXPECT_TRUE(Near(areas[keys[k]], counts[k] / double(N * N), kClosedForm)) << keys[k];
    sum += areas[keys[k]].get<double>();
  }
  EXPECT_NEAR(sum, 1.0, kAreaSum);
  // The paper's test applies to this plant: no point without a verdict.
  EXPECT_EQ(areas["paper_no_verdict"], 0.0);
  EXPECT_TRUE(Near(areas["exact_stable"], (counts[0] + counts[3]) / double(N * N), kClosedForm));
  EXPECT_EQ(areas.size(), 6u) << areas.dump();

  // boundary.csv (p, q in region.csv's order) and region.json's boundary: the contour
  // rho = 1, here the segment p = p*(q) = (1 - c^2)(1 - (1-q) alpha^2) / (c^2 (alpha^2 - 1))
  // (the exact scalar Markov test). Points traced along p (rows q = 0.95 and q = 1 on this grid) are
  // at the root in p; points traced along q (the columns p = 0, 0.05, ..., 0.5, left of
  // p*(1) = 0.5308) at the root in q.
  const Csv boundary = ReadCsv(dir / "boundary.csv");
  EXPECT_EQ(boundary.header, "p,q,rho,curve,traced");
  ASSERT_TRUE(doc["boundary"].is_array());
  ASSERT_EQ(boundary.rows.size(), doc["boundary"].size());
  int along_p = 0, along_q = 0;
  for (std::size_t k = 0; k < boundary.rows.size(); ++k) {
    const json& b = doc["boundary"][k];
    ASSERT_TRUE(b["q"].is_number() && b["p"].is_number()) << b.dump();
    ASSERT_EQ(boundary.rows[k].size(), 5u);
    EXPECT_TRUE(Near(b["p"], Number(boundary.rows[k][0]), kCsvDigits));
    EXPECT_TRUE(Near(b["q"], Number(boundary.rows[k][1]), kCsvDigits));
    EXPECT_TRUE(Near(b["rho"], Number(boundary.rows[k][2]), kCsvDigits));
    EXPECT_EQ(b["curve"], 0) << b.dump();  // one curve
    EXPECT_EQ(boundary.rows[k][3], "0");
    EXPECT_EQ(b["traced"], boundary.rows[k][4]);
    EXPECT_LE(std::abs(b["rho"].get<double>() - 1.0), kBoundaryRho) << b.dump();
    const double p = b["p"].get<double>(), q = b["q"].get<double>();
    if (b["traced"] == "p") {
      ++along_p;
      EXPECT_TRUE(Near(b["p"], (1 - kClosed2) * (1 - (1 - q) * kAlpha2) / (kClosed2 * (kAlpha2 - 1)), kBoundaryP))
          << b.dump();
    } else {
      ASSERT_EQ(b["traced"], "q") << b.dump();
      ++along_q;
      EXPECT_TRUE(Near(b["q"], 1 - (1 - p * kClosed2 * (kAlpha2 - 1) / (1 - kClosed2)) / kAlpha2, kBoundaryP))
          << b.dump();
    }
  }
  EXPECT_EQ(along_p, 2);   // q = 0.95, 1
  EXPECT_EQ(along_q, 11);  // p = 0, 0.05, ..., 0.5
  ASSERT_EQ(doc["boundary_curves"].size(), 1u) << doc["boundary_curves"].dump();
  EXPECT_EQ(doc["boundary_curves"][0]["points"], 13);
  EXPECT_EQ(doc["boundary_curves"][0]["closed"], false);
  EXPECT_EQ(doc["boundary_dropped"], 0);
  EXPECT_NE(r.out.find("boundary points dropped (not certified to |rho - 1| <= 1e-9): 0"), std::string::npos) << r.out;
}

TEST_F(CliRegion, MarkovPlotsAreValid) {
  const fs::path dir = work_ / "region";
  const RunResult r = Run({"region", Example("paper-markov-scalar-bursty.json"), "--grid", "20", "--out", dir.string()});
  ASSERT_EQ(r.exit_code, 0) << r.err;
  if (!CheckPlots(dir, {"region"}, r.out)) GTEST_SKIP() << "gnuplot not installed: only the .gp script was checked";
}

TEST_F(CliRegion, JsonFlagPrintsRegionJson) {
  const fs::path dir = work_ / "region";
  const json printed = RunJson({"region", Example("paper-markov-scalar-bursty.json"), "--grid", "10", "--out",
                                dir.string(), "--json"});
  EXPECT_EQ(printed, json::parse(ReadFile(dir / "region.json")));
  EXPECT_EQ(printed["model"], "markov");
}

TEST_F(CliRegion, PendulumHasNoPaperVerdict) {
  // ||A - BL||_2 = 1.741887705921 >= 1 for the pendulum with its LQR gain: the paper's
  // test does not apply, so its verdict is "none" -- an empty paper_stable cell, not 0 --,
  // paper_line is null, the four paper fractions are 0 and paper_no_verdict is 1; the
  // legend says why the paper's line is absent.
  const fs::path dir = work_ / "region";
  const RunResult r = Run({"region", Example("pendulum-2x2.json"), "--model", "markov", "--grid", "12", "--out",
                           dir.string()});
  ASSERT_EQ(r.exit_code, 0) << r.err;
  const json doc = json::parse(ReadFile(dir / "region.json"));
  EXPECT_TRUE(doc["paper_line"].is_null()) << doc["paper_line"].dump();
  EXPECT_TRUE(Near(doc["closed_loop_spectral_norm"], 1.741887705921, kQuoted12Digits));
  for (const char* key : {"both_stable", "both_unstable", "paper_stable_exact_unstable", "paper_unstable_exact_stable"})
    EXPECT_EQ(doc["areas"][key], 0.0) << key;
  EXPECT_EQ(doc["areas"]["paper_no_verdict"], 1.0);
  const Csv csv = ReadCsv(dir / "region.csv");
  ASSERT_EQ(csv.rows.size(), 144u);
  long stable = 0;
  for (const auto& row : csv.rows) {
    ASSERT_EQ(row.size(), 5u);
    EXPECT_EQ(row[4], "") << "paper_stable must be empty without a verdict";
    stable += row[3] == "1";
  }
  ASSERT_GT(stable, 0);
  EXPECT_TRUE(Near(doc["areas"]["exact_stable"], stable / 144.0, kClosedForm));
  for (const json& b : doc["boundary"]) EXPECT_LE(std::abs(b["rho"].get<double>() - 1.0), kBoundaryRho) << b.dump();
  const std::string gp = ReadFile(dir / "region.gp");
  EXPECT_NE(gp.find("paper line absent: ||A - BL||_2 = 1.742 ≥ 1, Thm 13/16 give no verdict"), std::string::npos) << gp;
  EXPECT_NE(r.out.find("no paper verdict 1"), std::string::npos) << r.out;
}

/// Reads `region.json`'s boundary as (p, q) pairs.
std::vector<std::pair<double, double>> BoundaryPoints(const json& doc) {
  std::vector<std::pair<double, double>> points;
  for (const json& b : doc["boundary"]) points.push_back({b["p"].get<double>(), b["q"].get<double>()});
  return points;
}

/// Consecutive points of each curve lie on the edges of one grid cell (side 1/N), and
/// boundary_curves partitions boundary: the points are ordered along the contour.
void ExpectOrderedAlongCurves(const json& doc, int N) {
  const double cell = 1.0 / N + 4 * kEps;  // one spacing, plus the rounding of k / N
  std::size_t first = 0;
  for (std::size_t c = 0; c < doc["boundary_curves"].size(); ++c) {
    const std::size_t count = doc["boundary_curves"][c]["points"].get<std::size_t>();
    for (std::size_t k = first; k < first + count; ++k) {
      EXPECT_EQ(doc["boundary"][k]["curve"], c) << k;
      if (k == first) continue;
      const json &a = doc["boundary"][k - 1], &b = doc["boundary"][k];
      EXPECT_LE(std::abs(a["p"].get<double>() - b["p"].get<double>()), cell) << "curve " << c << ", point " << k;
      EXPECT_LE(std::abs(a["q"].get<double>() - b["q"].get<double>()), cell) << "curve " << c << ", point " << k;
    }
    first += count;
  }
  EXPECT_EQ(first, doc["boundary"].size());
}

/// Every cell of the grid's interior (both corners' coordinates in {1/N, ..., 1}) whose
/// four corners do not share the verdict rho < 1 of region.json's `rho` has a boundary
/// point on its edges. Returns the number of such cells.
int ExpectAPointInEveryCrossedCell(const json& doc, int N) {
  const auto points = BoundaryPoints(doc);
  const auto stable = [&](int i, int j) { return doc["rho"][i][j].get<double>() < 1.0; };  // q index, p index
  const double slack = 4 * kEps;
  int crossed = 0;
  for (int i = 0; i + 1 < N; ++i)
    for (int j = 0; j + 1 < N; ++j) {
      const bool s = stable(i, j);
      if (s == stable(i + 1, j) && s == stable(i, j + 1) && s == stable(i + 1, j + 1)) continue;
      ++crossed;
      const double p0 = double(j + 1) / N, q0 = double(i + 1) / N;
      const bool has = std::any_of(points.begin(), points.end(), [&](const auto& x) {
        return x.first >= p0 - slack && x.first <= p0 + 1.0 / N + slack && x.second >= q0 - slack &&
               x.second <= q0 + 1.0 / N + slack;
      });
      EXPECT_TRUE(has) << "no boundary point in the cell with corner (p, q) = (" << p0 << ", " << q0 << ")";
    }
  return crossed;
}

TEST_F(CliRegion, ScalarBoundaryIsACurveThroughEveryCrossedCell) {
  // paper-markov-scalar.json on a 60 grid: the exact boundary, the segment from
  // (0, 1 - 1/alpha^2) to (p*(1), 1), runs at a slope dq/dp of about 0.17,
  // so tracing in p along rows alone found 6 points. As a contour it crosses 37 cells
  // (32 columns and 6 rows, one shared), each with a point, all on one ordered curve.
  const int N = 60;
  const fs::path dir = work_ / "region";
  const RunResult r = Run({"region", Example("paper-markov-scalar.json"), "--grid", std::to_string(N), "--out",
                           dir.string()});
  ASSERT_EQ(r.exit_code, 0) << r.err;
  const json doc = json::parse(ReadFile(dir / "region.json"));
  ASSERT_EQ(doc["boundary_curves"].size(), 1u) << doc["boundary_curves"].dump();
  EXPECT_EQ(doc["boundary_dropped"], 0);
  ExpectOrderedAlongCurves(doc, N);
  EXPECT_GE(ExpectAPointInEveryCrossedCell(doc, N), 30);
  EXPECT_GE(doc["boundary"].size(), 37u);
  for (const json& b : doc["boundary"]) {
    // The exact scalar test at the point: det(I - M) = 0 with M the 2x2 matrix
    // [[(1-p) c^2, q alpha^2], [p c^2, (1-q) alpha^2]], i.e. its Perron root is 1.
    const double p = b["p"].get<double>(), q = b["q"].get<double>();
    const double t = (1 - p) * kClosed2 + (1 - q) * kAlpha2;
    const double det = (1 - p) * kClosed2 * (1 - q) * kAlpha2 - p * q * kClosed2 * kAlpha2;
    const double rho = 0.5 * (t + std::sqrt(t * t - 4 * det));
    EXPECT_LE(std::abs(rho - 1.0), kBoundaryRho) << b.dump();
  }
}

TEST_F(CliRegion, HorizontalBoundaryOfTheThreeByThreeIsTraced) {
  // two-input-3x3-markov.json with its LQR gain: the boundary runs almost along q = const,
  // so no grid row crossed it on a 20 grid and the old trace (in p only) found no point.
  // Now every column crosses it; each point is checked against the dense Kronecker
  // eigensolve done here (with the gain analyze reports).
  const int N = 20;
  const std::string spec = Example("two-input-3x3-markov.json");
  const fs::path dir = work_ / "region";
  const RunResult r = Run({"region", spec, "--grid", std::to_string(N), "--out", dir.string()});
  ASSERT_EQ(r.exit_code, 0) << r.err;
  const json doc = json::parse(ReadFile(dir / "region.json"));
  int along_q = 0;
  for (const json& b : doc["boundary"]) along_q += b["traced"] == "q";
  EXPECT_GE(along_q, N) << doc["boundary"].dump();
  EXPECT_EQ(doc["boundary_dropped"], 0);
  ExpectOrderedAlongCurves(doc, N);
  EXPECT_GT(ExpectAPointInEveryCrossedCell(doc, N), 0);
  const json analysis = RunJson({"analyze", spec, "--json"});
  const json plant = json::parse(ReadFile(spec))["plant"];
  const Eigen::MatrixXd A = ToMatrix(plant["A"]), B = ToMatrix(plant["B"]), L = ToMatrix(analysis["gain"]["L"]);
  const Eigen::MatrixXd W = Eigen::MatrixXd::Identity(A.rows(), A.rows());
  for (const json& b : doc["boundary"]) {
    const double rho = DenseMarkov(A, B, L, W, b["p"].get<double>(), b["q"].get<double>()).rho;
    EXPECT_LE(std::abs(rho - 1.0), kBoundaryRho + kDenseEigen) << b.dump();
  }
}

TEST_F(CliRegion, MarkovFigureIsFitForAReport) {
  // Shading with labels, the boundary as a line, the spec's operating point, the title
  // from --title, the Greek rho in UTF-8 (no Symbol font), and a PDF beside PNG and SVG.
  const fs::path dir = work_ / "region";
  const RunResult r = Run({"region", Example("paper-markov-scalar-bursty.json"), "--grid", "20", "--out", dir.string(),
                           "--title", "Bursty losses: where ρ < 1"});
  ASSERT_EQ(r.exit_code, 0) << r.err;
  const std::string gp = ReadFile(dir / "region.gp");
  EXPECT_NE(gp.find("set title 'Bursty losses: where ρ < 1'"), std::string::npos) << gp;
  EXPECT_EQ(gp.find("{/Symbol"), std::string::npos) << gp;
  EXPECT_NE(gp.find("set label 1 'mean-square stable (ρ < 1)'"), std::string::npos) << gp;
  EXPECT_NE(gp.find("set label 2 'unstable (ρ ≥ 1)'"), std::string::npos) << gp;
  EXPECT_NE(gp.find("$boundary using 1:2 with lines"), std::string::npos) << gp;
  EXPECT_NE(gp.find("'spec: (p, q) = (0.05, 0.9)'"), std::string::npos) << gp;
  EXPECT_NE(gp.find("paper (Thm 13/16): p/q = 0.08493"), std::string::npos) << gp;
  EXPECT_NE(gp.find("set terminal pdfcairo"), std::string::npos) << gp;
  if (!CheckPlots(dir, {"region"}, r.out)) GTEST_SKIP() << "gnuplot not installed: only the .gp script was checked";
  EXPECT_EQ(ReadFile(dir / "region.pdf").compare(0, 5, "%PDF-"), 0);
  const std::string svg = ReadFile(dir / "region.svg");
  EXPECT_NE(svg.find("ρ"), std::string::npos) << "no UTF-8 rho in the SVG";
  EXPECT_EQ(svg.find("Symbol"), std::string::npos) << "the SVG asks for the Symbol font";
}

// ---- region: Bernoulli ------------------------------------------------------------------

TEST_F(CliRegion, BernoulliScalarIntervalsAndCapacity) {
  const fs::path dir = work_ / "region";
  const RunResult r = Run({"region", Example("paper-bernoulli-scalar.json"), "--model", "bernoulli", "--grid", "20",
                           "--out", dir.string()});
  ASSERT_EQ(r.exit_code, 0) << r.command << "\n" << r.err;
  const json doc = json::parse(ReadFile(dir / "region.json"));
  EXPECT_EQ(doc["model"], "bernoulli");
  // P* = (1 - c^2) / (alpha^2 - c^2) = 0.078285181733458, and Theorem 7 gives the
  // same for a scalar plant; at C = 6: Theorem 4 0.0780340831305, data-rate 0.0916055885753.
  EXPECT_TRUE(Near(doc["exact"]["critical_p"], 0.078285181733458, kQuoted12Digits));
  EXPECT_TRUE(Near(doc["exact"]["critical_p"], (1 - kClosed2) / (kAlpha2 - kClosed2), kClosedForm));
  EXPECT_TRUE(Near(doc["paper"]["theorem7_bound"], 0.078285181733458, kQuoted12Digits));
  EXPECT_EQ(doc["paper"]["theorem7_applies"], true);
  EXPECT_TRUE(Near(doc["capacity"]["paper_theorem4_critical_p"], 0.0780340831305, kQuoted12Digits));
  EXPECT_TRUE(Near(doc["capacity"]["data_rate_critical_p"], 0.0916055885753, kQuoted12Digits));
  // The exact admissible set is one interval [0, p*).
  ASSERT_TRUE(doc["exact"]["admissible"].is_array());
  ASSERT_EQ(doc["exact"]["admissible"].size(), 1u) << doc["exact"].dump();
  EXPECT_TRUE(Near(doc["exact"]["admissible"][0]["lower"], 0.0, kClosedForm));
  EXPECT_TRUE(Near(doc["exact"]["admissible"][0]["upper"], 0.078285181733458, kQuoted12Digits));

  // region.csv: p = k/N for k = 0..N (region_command.cpp), rho = p alpha^2 + (1-p) c^2.
  const Csv csv = ReadCsv(dir / "region.csv");
  EXPECT_EQ(csv.header, "p,rho,exact_stable,paper_stable");
  ASSERT_EQ(csv.rows.size(), doc["grid"]["p"].size());
  ASSERT_EQ(csv.rows.size(), doc["rho"].size());
  bool found = false;
  for (std::size_t k = 0; k < csv.rows.size(); ++k) {
    const auto& row = csv.rows[k];
    ASSERT_EQ(row.size(), 4u);
    const double p = Number(row[0]), rho = Number(row[1]);
    EXPECT_TRUE(Near(doc["grid"]["p"][k], p, kCsvDigits));
    EXPECT_TRUE(Near(doc["rho"][k], rho, kCsvDigits));
    EXPECT_TRUE(NearValue(rho, p * kAlpha2 + (1 - p) * kClosed2, kCsvDigits)) << "p = " << p;
    EXPECT_EQ(row[2], p < 0.078285181733458 ? "1" : "0") << "p = " << p;
    EXPECT_EQ(row[3], p < 0.078285181733458 ? "1" : "0") << "p = " << p;
    if (std::abs(p - 0.05) < kLookup) {
      found = true;
      // 0.05 * 10.89 + 0.95 * 0.16 = 0.6965.
      EXPECT_TRUE(NearValue(rho, 0.6965, kCsvDigits));
    }
  }
  EXPECT_TRUE(found) << "no row p = 0.05";
  if (!CheckPlots(dir, {"region"}, r.out)) GTEST_SKIP() << "gnuplot not installed";
}

/// The two numbers of the first "set yrange [a:b]" in a gnuplot script.
std::optional<std::pair<double, double>> YRange(const std::string& gp) {
  const std::size_t at = gp.find("set yrange [");
  if (at == std::string::npos) return std::nullopt;
  const std::size_t colon = gp.find(':', at), close = gp.find(']', at);
  if (colon == std::string::npos || close == std::string::npos) return std::nullopt;
  return std::make_pair(std::stod(gp.substr(at + 12, colon - at - 12)), std::stod(gp.substr(colon + 1, close - colon - 1)));
}

TEST_F(CliRegion, BernoulliFigureFitsTheData) {
  // paper-bernoulli-scalar.json: rho(p) = p alpha^2 + (1-p) c^2 runs from c^2 = 0.16 to
  // alpha^2 = 10.89, so the y-range must hold [0.16, 10.89] (and rho = 1), logarithmic,
  // and not waste decades: within a factor 2 of the data at both ends.
  const fs::path dir = work_ / "region";
  const RunResult r = Run({"region", Example("paper-bernoulli-scalar.json"), "--model", "bernoulli", "--grid", "20",
                           "--out", dir.string(), "--title", "Bernoulli losses"});
  ASSERT_EQ(r.exit_code, 0) << r.err;
  const std::string gp = ReadFile(dir / "region.gp");
  EXPECT_NE(gp.find("set logscale y"), std::string::npos) << gp;
  const auto range = YRange(gp);
  ASSERT_TRUE(range.has_value()) << gp;
  EXPECT_LT(range->first, kClosed2);
  EXPECT_GT(range->first, kClosed2 / 2);
  EXPECT_GT(range->second, kAlpha2);
  EXPECT_LT(range->second, 2 * kAlpha2);
  EXPECT_NE(gp.find("set title 'Bernoulli losses'"), std::string::npos) << gp;
  EXPECT_NE(gp.find("'stable (ρ < 1)'"), std::string::npos) << gp;
  EXPECT_NE(gp.find("'unstable (ρ ≥ 1)'"), std::string::npos) << gp;
  EXPECT_NE(gp.find("'spec: p = 0.05'"), std::string::npos) << gp;
  EXPECT_EQ(gp.find("{/Symbol"), std::string::npos) << gp;
  if (!CheckPlots(dir, {"region"}, r.out)) GTEST_SKIP() << "gnuplot not installed";
  EXPECT_EQ(ReadFile(dir / "region.pdf").compare(0, 5, "%PDF-"), 0);
}

TEST_F(CliRegion, ProgressOnlyOnATerminalAndNotWithQuiet) {
  // The bar is drawn on stderr only when stderr is a terminal and the run takes more than
  // about a second (a 400 x 400 grid of the 3x3 plant: about that on an idle core).
  // A pipe (as here) never gets it; a pseudo-terminal (util-linux `script`) does, unless
  // --quiet. (--json turns it off in the same expression as --quiet, region_command.cpp.)
  const std::vector<std::string> args = {"region", Example("two-input-3x3-markov.json"), "--grid", "400",
                                         "--threads", "1", "--out", (work_ / "region").string()};
  const auto start = std::chrono::steady_clock::now();
  const RunResult piped = Run(args);
  const double seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  ASSERT_EQ(piped.exit_code, 0) << piped.err;
  EXPECT_TRUE(piped.err.empty()) << piped.err;
  if (!fs::is_regular_file("/usr/bin/script")) GTEST_SKIP() << "no /usr/bin/script for a pseudo-terminal";
  const auto on_terminal = [&](const std::string& extra) {
    std::string command = COVOP_BINARY;
    for (const std::string& a : args) command += " '" + a + "'";
    return RunProgram("/usr/bin/script", {"-qec", command + extra, "/dev/null"});
  };
  const RunResult silent = on_terminal(" --quiet");
  ASSERT_EQ(silent.exit_code, 0) << silent.out << silent.err;
  EXPECT_EQ(silent.out.find("\r["), std::string::npos) << silent.out.substr(0, 400);
  // The bar waits a second before drawing: on a machine that runs the grid faster than
  // that (with margin for the redraw interval) there is nothing to see.
  if (seconds < 1.5) GTEST_SKIP() << "the grid took " << seconds << " s, too short for the bar";
  const RunResult shown = on_terminal("");
  ASSERT_EQ(shown.exit_code, 0) << shown.out << shown.err;
  // The machine's load changes between runs: judge this run by the grid time it reports
  // ("... grid in X s"; the process's wall time also counts drawing the figures).
  const std::size_t at = shown.out.find(" grid in ");
  ASSERT_NE(at, std::string::npos) << shown.out;
  const double grid_seconds = std::stod(shown.out.substr(at + 9));
  if (grid_seconds < 1.5) GTEST_SKIP() << "the grid took " << grid_seconds << " s on the terminal run";
  EXPECT_NE(shown.out.find("\r["), std::string::npos) << "no progress bar on a terminal: " << shown.out;
}

TEST_F(CliRegion, VerifyRhoFigureHasTheDiagonalAndRhoOne) {
  // verify's rho.png: fitted against exact rho. y = x is the diagonal only when both axes
  // share one range on a square plot (a line "from graph 0,0 to graph 1,1" is not y = x
  // otherwise); reference lines at rho = 1 on both axes.
  const json batch = {{"name", "three"},
                      {"systems", {Example("paper-bernoulli-scalar.json"), Example("paper-markov-scalar.json"),
                                   Example("pendulum-2x2.json")}},
                      {"estimator", "importance"},
                      {"trajectories", 2000},
                      {"steps", 100},
                      {"seed", 1}};
  const std::string path = WriteSpec("batch.json", batch.dump());
  const fs::path dir = work_ / "verify";
  const RunResult r = Run({"verify", path, "--out", dir.string()});
  ASSERT_EQ(r.exit_code, 0) << r.err;
  const std::string gp = ReadFile(dir / "rho.gp");
  EXPECT_NE(gp.find("set size ratio -1"), std::string::npos) << gp;
  const std::size_t x = gp.find("set xrange ["), y = gp.find("set yrange [");
  ASSERT_NE(x, std::string::npos) << gp;
  ASSERT_NE(y, std::string::npos) << gp;
  EXPECT_EQ(gp.substr(x + 12, gp.find(']', x) - x - 12), gp.substr(y + 12, gp.find(']', y) - y - 12)) << gp;
  const auto range = YRange(gp);
  ASSERT_TRUE(range.has_value());
  EXPECT_LT(range->first, 1.0);
  EXPECT_GT(range->second, 1.0);  // rho = 1 is in view
  EXPECT_NE(gp.find("x with lines"), std::string::npos) << gp;
  EXPECT_NE(gp.find("set arrow from 1, graph 0 to 1, graph 1"), std::string::npos) << gp;
  EXPECT_NE(gp.find("set arrow from graph 0, first 1 to graph 1, first 1"), std::string::npos) << gp;
  EXPECT_EQ(gp.find("from graph 0,0 to graph 1,1"), std::string::npos) << gp;
  if (!CheckPlots(dir, {"rho"}, r.out)) GTEST_SKIP() << "gnuplot not installed";
}

// ---- region: bad input ------------------------------------------------------------------

TEST_F(CliRegion, BadInputExitsTwoNamingTheFlagAndWritesNothing) {
  const std::string bursty = Example("paper-markov-scalar-bursty.json");
  const std::string out = (work_ / "out").string();
  const std::string missing_parent = (work_ / "no-such-folder" / "out").string();
  struct Case {
    std::vector<std::string> args;
    std::string flag;
  };
  const std::vector<Case> cases = {
      {{"region", bursty, "--grid", "1", "--out", out}, "--grid"},
      {{"region", bursty, "--model", "foo", "--out", out}, "--model"},
      {{"region", bursty, "--grid", "5", "--out", missing_parent}, "--out"},
  };
  for (const Case& c : cases) {
    for (const bool with_json : {false, true}) {
      std::vector<std::string> args = c.args;
      if (with_json) args.push_back("--json");
      const RunResult r = Run(args);
      SCOPED_TRACE(r.command);
      EXPECT_EQ(r.exit_code, 2) << r.err;
      EXPECT_NE(r.err.find("covop: " + c.flag + ": "), std::string::npos) << r.err;
      EXPECT_TRUE(r.out.empty()) << r.out;
      if (with_json) {
        const json error = ErrorObject(r.err);
        ASSERT_TRUE(error.is_object()) << r.err;
        EXPECT_EQ(error["error"]["field"], c.flag);
      }
      EXPECT_EQ(WorkFiles(), std::set<std::string>{}) << "files were created";
    }
  }
}

// ---- curves ---------------------------------------------------------------------------

class CliCurves : public CliFixture {};

/// The curves.csv cell as an optional number ("" = no admissible p).
std::optional<double> Cell(const std::string& text) {
  if (text.empty()) return std::nullopt;
  return Number(text);
}

TEST_F(CliCurves, DefaultsReproduceThePaperFigures) {
  const fs::path dir = work_ / "curves";
  const RunResult r = Run({"curves", "--out", dir.string()});
  ASSERT_EQ(r.exit_code, 0) << r.command << "\n" << r.err;
  const Csv csv = ReadCsv(dir / "curves.csv");
  EXPECT_EQ(csv.header, "alpha,capacity_bits,p_paper,p_paper_best_gain,p_data_rate,pq_ratio_paper_markov");
  // Defaults: alphas 1.5, 2, 3.3, 5 and capacities 0:12:0.1 (121 values).
  ASSERT_EQ(csv.rows.size(), 4u * 121u);
  const std::vector<double> alphas = {1.5, 2.0, 3.3, 5.0};
  bool found_reference = false;
  for (std::size_t k = 0; k < csv.rows.size(); ++k) {
    const auto& row = csv.rows[k];
    ASSERT_EQ(row.size(), 6u) << k;
    const double alpha = Number(row[0]), C = Number(row[1]);
    EXPECT_EQ(alpha, alphas[k / 121]) << k;
    EXPECT_TRUE(NearValue(C, 0.1 * double(k % 121), kCsvDigits)) << k;
    const auto p_paper = Cell(row[2]), p_best = Cell(row[3]), p_rate = Cell(row[4]), pq = Cell(row[5]);
    if (k % 121 == 0) {
      // C = 0: below every floor, no p is admissible.
      EXPECT_FALSE(p_paper || p_best || p_rate || pq) << "alpha " << alpha << " at C = 0";
    }
    for (const auto& v : {p_paper, p_best, p_rate})
      if (v) {
        EXPECT_GT(*v, 0.0);
        EXPECT_LE(*v, 1.0);
      }
    // Invariants: the data-rate theorem is exact for any coder, so the
    // paper's Theorem 4 coder admits no more; the best gain is optimal in the same model.
    if (p_paper && p_rate) {
      EXPECT_LE(*p_paper, *p_rate * (1 + kCsvDigits)) << alpha << ", C = " << C;
    }
    if (p_paper) {
      ASSERT_TRUE(p_best.has_value()) << alpha << ", C = " << C;
      EXPECT_LE(*p_paper, *p_best * (1 + kCsvDigits)) << alpha << ", C = " << C;
    }
    if (alpha == 3.3 && std::abs(C - 6.0) < kLookup) {
      found_reference = true;
      // The public reference values at C = 6: Theorem 4 and the data-rate theorem.
      ASSERT_TRUE(p_paper && p_rate && p_best && pq);
      EXPECT_TRUE(NearValue(*p_paper, 0.0780340831305, kQuoted12Digits));
      EXPECT_TRUE(NearValue(*p_rate, 0.0916055885753, kQuoted12Digits));
      // Data-rate theorem: (p + (1-p) 2^-2C) alpha^2 < 1.
      const double tail = std::ldexp(1.0, -12);
      EXPECT_TRUE(NearValue(*p_rate, (1 / kAlpha2 - tail) / (1 - tail), kCsvDigits));
      // Theorem 13 part 2: (1 - c^2 - eta G) / (alpha^2 - 1), eta = 2 pi e / 2^(2C), G = l^2 / 12.
      const double eta = 2 * M_PI * M_E * tail, G = 2.9 * 2.9 / 12;
      EXPECT_TRUE(NearValue(*pq, (1 - kClosed2 - eta * G) / (kAlpha2 - 1), kCsvDigits));
      // Best scalar gain (curves_command.cpp): w0 = alpha^2 eta / (12 + eta).
      const double w0 = kAlpha2 * eta / (12 + eta);
      EXPECT_TRUE(NearValue(*p_best, (1 - w0) / (kAlpha2 - w0), kCsvDigits));
    }
  }
  EXPECT_TRUE(found_reference) << "no row alpha = 3.3, C = 6";

  // curves.json carries the same numbers (null where the CSV cell is empty).
  const json doc = json::parse(ReadFile(dir / "curves.json"));
  EXPECT_TRUE(Near(doc["closed_loop"], 0.4, kClosedForm));
  EXPECT_TRUE(Near(doc["b"], 1.0, kClosedForm));
  ASSERT_EQ(doc["capacity_bits"].size(), 121u);
  ASSERT_EQ(doc["series"].size(), 4u);
  const char* columns[4] = {"p_paper", "p_paper_best_gain", "p_data_rate", "pq_ratio_paper_markov"};
  for (std::size_t s = 0; s < 4; ++s) {
    const json& series = doc["series"][s];
    EXPECT_TRUE(Near(series["alpha"], alphas[s], kClosedForm));
    for (int c = 0; c < 4; ++c) {
      ASSERT_EQ(series[columns[c]].size(), 121u) << columns[c];
      for (std::size_t k = 0; k < 121; ++k) {
        const std::string& cell = csv.rows[s * 121 + k][2 + c];
        const json& value = series[columns[c]][k];
        if (cell.empty()) {
          EXPECT_TRUE(value.is_null()) << columns[c] << " " << s << ", " << k << ": " << value.dump();
        } else {
          EXPECT_TRUE(Near(value, Number(cell), kCsvDigits)) << columns[c] << " " << s << ", " << k;
        }
      }
    }
  }
  if (!CheckPlots(dir, {"curves", "curves_markov"}, r.out)) GTEST_SKIP() << "gnuplot not installed";
}

TEST_F(CliCurves, SpecSetsTheClosedLoop) {
  // paper-bernoulli-scalar.json: alpha - b l = 3.3 - 2.9 = 0.4, b = 1.
  const fs::path dir = work_ / "curves";
  const RunResult r = Run({"curves", Example("paper-bernoulli-scalar.json"), "--out", dir.string()});
  ASSERT_EQ(r.exit_code, 0) << r.err;
  const json doc = json::parse(ReadFile(dir / "curves.json"));
  EXPECT_TRUE(Near(doc["closed_loop"], 0.4, kClosedForm));
  EXPECT_TRUE(Near(doc["b"], 1.0, kClosedForm));
  EXPECT_EQ(doc["name"], "paper-bernoulli-scalar");
  // With the loop held at 0.4, l = (alpha - 0.4) / b: 2.9 at alpha = 3.3.
  for (const json& s : doc["series"]) {
    if (std::abs(s["alpha"].get<double>() - 3.3) < kLookup) {
      EXPECT_TRUE(Near(s["gain_l"], 2.9, kClosedForm));
    }
  }
  // --closed-loop 0.2 without a spec changes the paper's curve but not the data-rate one.
  const fs::path other = work_ / "curves-0.2";
  ASSERT_EQ(Run({"curves", "--closed-loop", "0.2", "--out", other.string()}).exit_code, 0);
  const json doc2 = json::parse(ReadFile(other / "curves.json"));
  EXPECT_TRUE(Near(doc2["closed_loop"], 0.2, kClosedForm));
  EXPECT_EQ(doc2["series"][2]["p_data_rate"], doc["series"][2]["p_data_rate"]);
  EXPECT_NE(doc2["series"][2]["p_paper"], doc["series"][2]["p_paper"]);
}

TEST_F(CliCurves, BadInputExitsTwoNamingTheFlag) {
  const std::string out = (work_ / "out").string();
  struct Case {
    std::vector<std::string> args;
    std::string flag;
  };
  const std::vector<Case> cases = {
      {{"curves", "--alphas", "0.5", "--out", out}, "--alphas"},  // |alpha| must exceed 1
      {{"curves", "--capacity", "5:1:0.1", "--out", out}, "--capacity"},  // stop < start
      {{"curves", "--alphas", "x", "--out", out}, "--alphas"},
      {{"curves", "--out", (work_ / "no-such-folder" / "out").string()}, "--out"},
  };
  for (const Case& c : cases) {
    const RunResult r = Run(c.args);
    SCOPED_TRACE(r.command);
    EXPECT_EQ(r.exit_code, 2) << r.err;
    EXPECT_NE(r.err.find("covop: " + c.flag + ": "), std::string::npos) << r.err;
    EXPECT_TRUE(r.out.empty()) << r.out;
    EXPECT_EQ(WorkFiles(), std::set<std::string>{}) << "files were created";
  }
}

// ---- bench region -----------------------------------------------------------------------

class CliBenchRegion : public CliFixture {};

TEST_F(CliBenchRegion, SmallRunReportsTheBar) {
  // Only the report's shape and its invariants: timings are a benchmark's job, not a test's.
  const json j = RunJson({"bench", "region", "--grid", "30", "--n", "3", "--json"});
  ASSERT_TRUE(j.is_object());
  ASSERT_TRUE(j["seconds"].is_number()) << j.dump();
  EXPECT_GE(j["seconds"].get<double>(), 0.0);
  EXPECT_EQ(j["points"], 900);
  EXPECT_EQ(j["n"], 3);
  EXPECT_EQ(j["grid"], 30);
  EXPECT_EQ(j["identical_across_thread_counts"], true);
  ASSERT_TRUE(j["boundary_max_abs_rho_minus_one"].is_number()) << j.dump();
  EXPECT_LE(j["boundary_max_abs_rho_minus_one"].get<double>(), kBoundaryRho);
  EXPECT_TRUE(j["seed"].is_number_integer()) << j.dump();
}

TEST_F(CliBenchRegion, BadInputExitsTwo) {
  for (const auto& [args, flag] :
       {std::pair<std::vector<std::string>, std::string>{{"bench", "region", "--n", "0"}, "--n"},
        std::pair<std::vector<std::string>, std::string>{{"bench", "region", "--grid", "1"}, "--grid"}}) {
    const RunResult r = Run(args);
    SCOPED_TRACE(r.command);
    EXPECT_EQ(r.exit_code, 2) << r.err;
    EXPECT_NE(r.err.find("covop: " + flag + ": "), std::string::npos) << r.err;
  }
}

}  // namespace
}  // namespace covop

namespace covop {
namespace {

using covop::testing::kBisectionBracket;
using covop::testing::kFewRoundings;

// A Kalman estimator's loop over both links' loss probabilities: separation makes the
// region a rectangle whose edges are the critical values. a = 1.5, one input, c = 1: the
// filter's lambda_c = 1 - 1/a^2 (exact, scalar) and the controller's p_c = 1/a^2 (scalar
// modified Riccati equation), so on the 11 x 11 grid of {0, 0.1, ..., 1}^2 the cost is bounded
// at the 5 x 5 points with both losses below 1/a^2 = 0.444 and unbounded elsewhere (no grid
// point falls inside the tiny brackets).
using nlohmann::json;
namespace fs = std::filesystem;
using cli_test::CliFixture;
using cli_test::ReadFile;
using cli_test::RunResult;

class CliLqgRegion : public CliFixture {};

TEST_F(CliLqgRegion, SeparationRectangle) {
  const std::string spec = WriteSpec("lqg-region.json", R"({"plant": {"A": [[1.5]], "B": [[1]], "C": [[1]], "V": [[1]]},
    "gain": {"L": [[1]]}, "network": {"sensor": {"loss": {"model": "bernoulli", "p": 0.1}},
    "actuator": {"loss": {"model": "bernoulli", "p": 0.2}}}, "estimator": {"type": "kalman"}})");
  const json doc = RunJson({"region", spec, "--grid", "10", "--out", (work_ / "lqg").string(), "--json"});
  EXPECT_EQ(doc["model"], "lqg");
  EXPECT_EQ(doc["x"], "network.sensor.loss.p");
  EXPECT_NEAR(doc["thresholds"]["sensor_exact"].get<double>(), 1 / 2.25, kFewRoundings);
  EXPECT_LE(doc["thresholds"]["actuator_loss_bounded_below"].get<double>(), 1 / 2.25);
  EXPECT_GE(doc["thresholds"]["actuator_loss_unbounded_above"].get<double>(), 1 / 2.25 - kBisectionBracket);
  EXPECT_NEAR(doc["fractions"]["bounded"].get<double>(), 25.0 / 121, kFewRoundings);
  EXPECT_NEAR(doc["fractions"]["unbounded"].get<double>(), 96.0 / 121, kFewRoundings);
  EXPECT_EQ(doc["verdict"][2][3], "bounded");    // (0.2, 0.3)
  EXPECT_EQ(doc["verdict"][5][0], "unbounded");  // sensor loss 0.5 > 1/a^2
  const std::string csv = ReadFile(work_ / "lqg" / "region.csv");
  EXPECT_EQ(csv.substr(0, csv.find('\n')), "x,y,class,verdict");
  // Without acknowledgements separation does not hold: refused, naming the estimator.
  const std::string udp_spec = WriteSpec("lqg-region-udp.json", R"({"plant": {"A": [[1.5]], "B": [[1]], "C": [[1]],
    "V": [[1]]}, "gain": {"L": [[1]]}, "network": {"sensor": {"loss": {"model": "bernoulli", "p": 0.1}},
    "acknowledged": false}, "estimator": {"type": "kalman"}})");
  const RunResult refused = Run({"region", udp_spec, "--out", (work_ / "udp").string()});
  EXPECT_EQ(refused.exit_code, 2);
  EXPECT_NE(refused.err.find("estimator"), std::string::npos) << refused.err;
  EXPECT_FALSE(fs::exists(work_ / "udp" / "region.json"));
}

}  // namespace
}  // namespace covop
