// Plant identification from a logged run; the model, estimators and their
// assumptions are in identify.hpp.
#include "covop/design/identify.hpp"

#include "covop/core/text.hpp"

#include <ceres/ceres.h>

#include <algorithm>
#include <cerrno>
#include <charconv>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <limits>
#include <map>
#include <memory>
#include <random>
#include <set>
#include <sstream>
#include <stdexcept>
#include <system_error>

#include "covop/core/errors.hpp"
#include "covop/core/option_error.hpp"
#include "ceres_support.hpp"
#include "covop/core/json_io.hpp"
#include "covop/core/linalg.hpp"
#include "covop/core/spec.hpp"
#include "covop/design/dare.hpp"
#include "covop/design/subspace.hpp"
#include "covop/lyapunov/stability.hpp"

namespace covop::design {

// ---- enums and options ---------------------------------------------------------------------

std::string_view to_string(RobustLoss loss) {
  switch (loss) {
    case RobustLoss::kNone: return "none";
    case RobustLoss::kHuber: return "huber";
    case RobustLoss::kCauchy: return "cauchy";
  }
  return "unknown";
}

RobustLoss robust_loss_from_string(std::string_view name, const std::string& field) {
  for (const auto loss : {RobustLoss::kNone, RobustLoss::kHuber, RobustLoss::kCauchy})
    if (name == to_string(loss)) return loss;
  throw InputError(field, "unknown robust loss '" + std::string(name) + "' (allowed: none, huber, cauchy)");
}

namespace {

/// Six significant digits, for messages and the spec's description.
std::string shown(double value) { return significant(value, 6); }

}  // namespace

void IdentificationOptions::validate() const {
  if (!(std::isfinite(robust_scale) && robust_scale > 0))
    throw option_error("IdentificationOptions.robust_scale", "must be finite and > 0", robust_scale);
  if (max_iterations < 1)
    throw option_error("IdentificationOptions.max_iterations", "must be >= 1", max_iterations);
  if (bootstrap_draws < 0)
    throw option_error("IdentificationOptions.bootstrap_draws", "must be >= 0", bootstrap_draws);
}

// ---- the CSV log ---------------------------------------------------------------------------

namespace {

std::vector<std::string_view> split_commas(std::string_view line) {
  std::vector<std::string_view> cells;
  std::size_t start = 0;
  while (true) {
    const std::size_t comma = line.find(',', start);
    cells.push_back(line.substr(start, comma == std::string_view::npos ? std::string_view::npos : comma - start));
    if (comma == std::string_view::npos) return cells;
    start = comma + 1;
  }
}

/// "x1", "x2", ...: the index after `prefix`, or 0 when the cell is not prefix<digits>.
int indexed_name(std::string_view cell, char prefix) {
  if (cell.size() < 2 || cell[0] != prefix || cell[1] == '0') return 0;
  int index = 0;
  const auto [end, error] = std::from_chars(cell.data() + 1, cell.data() + cell.size(), index);
  return error == std::errc() && end == cell.data() + cell.size() ? index : 0;
}

std::string quoted(std::string_view text) {
  constexpr std::size_t kShown = 40;  // a runaway cell is cut in the message
  return "'" + std::string(text.substr(0, kShown)) + (text.size() > kShown ? "...'" : "'");
}

}  // namespace

namespace {

/// What read_table reads: the state (x) or output (y) columns, u, and received (required
/// for state logs, optional for output logs).
struct TableKind {
  char letter = 'x';            ///< 'x' or 'y'
  bool received_required = true;
  const char* expected_header = "k,x1..xn,u1..um,received with n, m >= 1";
  const char* example = "k=t,x1=pos,x2=vel,u1=force,received=ok";
};
constexpr TableKind kStateTable{};
constexpr TableKind kOutputTable{'y', false, "k,y1..yp,u1..um[,received] with p, m >= 1",
                                 "k=t,y1=pos,u1=force,received=ok"};

/// Every row of the log: the x or y columns (one column per row), u, received.
struct Table {
  std::string hash;
  std::int64_t first_step = 0;
  Matrix signal;  ///< n (or p) x rows
  Matrix u;       ///< m x rows
  std::optional<std::vector<int>> received;  ///< rows entries
};

std::string read_bytes(const std::string& path) {
  std::string bytes;
  const auto fail = [&path](int error) {
    throw InputError(path, std::string("cannot read the log: ") + std::strerror(error));
  };
  std::unique_ptr<std::FILE, int (*)(std::FILE*)> file(std::fopen(path.c_str(), "rb"), &std::fclose);
  if (!file) fail(errno);
  char buffer[1 << 16];
  while (const std::size_t count = std::fread(buffer, 1, sizeof buffer, file.get())) bytes.append(buffer, count);
  if (std::ferror(file.get())) fail(errno);  // e.g. EISDIR: fopen succeeds on a folder
  return bytes;
}

Table read_table(const std::string& path, const std::optional<std::string>& columns, const TableKind& kind) {
  const char letter = kind.letter;
  const std::string signal_name(1, letter);
  const std::string bytes = read_bytes(path);
  if (bytes.empty())
    throw InputError(path, std::string("empty file (expected the header ") +
                               (letter == 'x' ? "k,x1..xn,u1..um,received" : "k,y1..yp,u1..um[,received]") + ")");

  // Lines, without a trailing "\r"; one final newline is allowed, blank lines are not.
  std::vector<std::string_view> lines;
  {
    std::string_view rest(bytes);
    while (!rest.empty()) {
      const std::size_t newline = rest.find('\n');
      std::string_view line = rest.substr(0, newline);
      if (!line.empty() && line.back() == '\r') line.remove_suffix(1);
      lines.push_back(line);
      if (newline == std::string_view::npos) break;
      rest.remove_prefix(newline + 1);
    }
  }

  // The roles: column indices of k (optional), x1..xn, u1..um, received.
  const std::vector<std::string_view> header = split_commas(lines.front());
  std::optional<std::size_t> k_column;
  std::vector<std::size_t> x_columns, u_columns;
  std::optional<std::size_t> received_column;
  if (!columns) {
    const std::string expected_header = kind.expected_header;
    const auto bad_header = [&](const std::string& why) {
      throw InputError(path, "line 1: expected the header " + expected_header + "; " + why + " (got " +
                                 quoted(lines.front()) + "); a log with its own column names needs a column mapping (read_log_csv.columns)");
    };
    const bool has_received = !header.empty() && header.back() == "received";
    if (kind.received_required) {
      if (header.size() < 4 || header.front() != "k" || !has_received)
        bad_header("it must start with k and end with received, with at least one x and one u");
    } else if (header.size() < 3 || header.front() != "k") {
      bad_header("it must start with k, with at least one y and one u");
    }
    const std::size_t end = has_received ? header.size() - 1 : header.size();
    int n = 0, m = 0;
    std::size_t column = 1;
    while (column < end && indexed_name(header[column], letter) == n + 1) x_columns.push_back(column), ++n, ++column;
    while (column < end && indexed_name(header[column], 'u') == m + 1) u_columns.push_back(column), ++m, ++column;
    if (n == 0) bad_header(letter == 'x' ? "no state columns x1, x2, ..." : "no output columns y1, y2, ...");
    if (m == 0) bad_header("no input columns u1, u2, ... after " + signal_name + std::to_string(n));
    if (column != end)
      bad_header("column " + std::to_string(column + 1) + " is " + quoted(header[column]) + ", expected " +
                 (m ? "u" + std::to_string(m + 1) : signal_name + std::to_string(n + 1)) + " or received");
    k_column = 0;
    if (has_received) received_column = header.size() - 1;
  } else {
    // covop=log pairs.
    const auto bad = [&kind](const std::string& why) {
      throw InputError("read_log_csv.columns", why + " (expected e.g. " + kind.example + ")");
    };
    std::map<int, std::size_t> xs, us;
    std::optional<std::size_t> received;
    std::set<std::string_view> used;
    const auto find = [&](std::string_view name) -> std::size_t {
      for (std::size_t c = 0; c < header.size(); ++c)
        if (header[c] == name) return c;
      throw InputError(path, "line 1: the column mapping (read_log_csv.columns) names the column " + quoted(name) + ", which the header " +
                                 quoted(lines.front()) + " does not have");
    };
    for (const std::string_view pair : split_commas(*columns)) {
      const std::size_t eq = pair.find('=');
      if (eq == std::string_view::npos || eq == 0 || eq + 1 == pair.size()) bad("'" + std::string(pair) + "' is not covop=log");
      const std::string_view role = pair.substr(0, eq), name = pair.substr(eq + 1);
      if (!used.insert(name).second) bad("the log column '" + std::string(name) + "' is mapped twice");
      const std::size_t index = find(name);
      if (role == "k") {
        if (k_column) bad("k is mapped twice");
        k_column = index;
      } else if (role == "received") {
        if (received) bad("received is mapped twice");
        received = index;
      } else if (const int xi = indexed_name(role, letter); xi > 0) {
        if (!xs.emplace(xi, index).second) bad(std::string(role) + " is mapped twice");
      } else if (const int ui = indexed_name(role, 'u'); ui > 0) {
        if (!us.emplace(ui, index).second) bad(std::string(role) + " is mapped twice");
      } else {
        bad("unknown covop column '" + std::string(role) + "' (allowed: k, " +
            (letter == 'x' ? "x1..xn" : "y1..yp") + ", u1..um, received)");
      }
    }
    if (xs.empty()) bad(letter == 'x' ? "no state column x1" : "no output column y1");
    if (us.empty()) bad("no input column u1");
    if (!received && kind.received_required) bad("no received column");
    for (const auto& [which, map] : {std::pair{letter, &xs}, std::pair{'u', &us}}) {
      int expected = 1;
      for (const auto& [index, column] : *map) {
        const std::string name(1, which);
        if (index != expected)
          bad(name + std::to_string(expected) + " is missing (the " + name +
              " columns must be numbered 1, 2, ... without gaps)");
        (which == letter ? x_columns : u_columns).push_back(column);
        ++expected;
      }
    }
    received_column = received;
  }
  const int n = static_cast<int>(x_columns.size()), m = static_cast<int>(u_columns.size());
  const std::size_t columns_count = header.size();

  std::size_t rows = lines.size() - 1;
  if (rows > 0 && lines.back().empty()) --rows;  // the final newline
  if (rows < 2)
    throw InputError(path, "expected at least two rows after the header (one transition), got " +
                               std::to_string(rows));

  Table log;
  log.hash = content_hash(bytes);
  log.signal.resize(n, static_cast<Eigen::Index>(rows));
  log.u.resize(m, static_cast<Eigen::Index>(rows));
  if (received_column) log.received.emplace(rows);
  std::vector<std::string_view> cells;
  const auto number = [&](std::string_view cell, std::size_t column, const std::string& where) {
    // from_chars takes no leading '+' (other writers than covop may emit one).
    const std::string_view digits = cell.size() > 1 && cell[0] == '+' && cell[1] != '-' ? cell.substr(1) : cell;
    double value = 0;
    const auto [end, error] = std::from_chars(digits.data(), digits.data() + digits.size(), value);
    if (error != std::errc() || end != digits.data() + digits.size() || !std::isfinite(value))
      throw InputError(path, where + std::string(header[column]) + ": expected a finite number, got " + quoted(cell));
    return value;
  };
  // A k column mapped by --columns may hold times (e.g. seconds): when its first two cells
  // are not both integers, equally spaced to 1e-6 of the spacing, and the steps count from 0.
  const auto is_integer = [](std::string_view cell) {
    std::int64_t k = 0;
    const auto [end, error] = std::from_chars(cell.data(), cell.data() + cell.size(), k);
    return error == std::errc() && end == cell.data() + cell.size();
  };
  bool k_is_time = false;
  if (k_column && columns) {
    const auto first = split_commas(lines[1]), second = split_commas(lines[2]);
    k_is_time = first.size() == columns_count && second.size() == columns_count &&
                !(is_integer(first[*k_column]) && is_integer(second[*k_column]));
  }
  double t0 = 0, spacing = 0;
  for (std::size_t r = 0; r < rows; ++r) {
    const std::string where = "line " + std::to_string(r + 2) + ": ";
    const std::string_view line = lines[r + 1];
    if (line.empty()) throw InputError(path, where + "blank line inside the log");
    cells = split_commas(line);
    if (cells.size() != columns_count)
      throw InputError(path, where + "expected " + std::to_string(columns_count) + " columns (as the header), got " +
                                 std::to_string(cells.size()));
    if (k_column && k_is_time) {
      const std::string column_name(header[*k_column]);
      const double t = number(cells[*k_column], *k_column, where);
      if (r == 0) {
        t0 = t;
      } else if (r == 1) {
        spacing = t - t0;
        if (!(spacing > 0)) throw InputError(path, where + column_name + ": times must increase");
      } else if (std::abs(t - (t0 + spacing * static_cast<double>(r))) >
                 internal::kTimeSpacingTolerance * spacing) {
        throw InputError(path, where + column_name + ": expected " + shown(t0 + spacing * static_cast<double>(r)) +
                                   " (rows must be equally spaced in time), got " + quoted(cells[*k_column]));
      }
    } else if (k_column) {
      const auto cell = cells[*k_column];
      std::int64_t k = 0;
      const auto [end, error] = std::from_chars(cell.data(), cell.data() + cell.size(), k);
      if (error != std::errc() || end != cell.data() + cell.size())
        throw InputError(path, where + std::string(header[*k_column]) + ": expected an integer, got " + quoted(cell));
      if (r == 0) {
        log.first_step = k;
      } else if (k != log.first_step + static_cast<std::int64_t>(r)) {
        throw InputError(path, where + std::string(header[*k_column]) + ": expected " +
                                   std::to_string(log.first_step + static_cast<std::int64_t>(r)) +
                                   " (rows must be consecutive steps), got " + quoted(cell));
      }
    }
    for (int i = 0; i < n; ++i)
      log.signal(i, static_cast<Eigen::Index>(r)) = number(cells[x_columns[i]], x_columns[i], where);
    for (int i = 0; i < m; ++i)
      log.u(i, static_cast<Eigen::Index>(r)) = number(cells[u_columns[i]], u_columns[i], where);
    if (received_column) {
      const auto cell = cells[*received_column];
      if (cell != "0" && cell != "1")
        throw InputError(path, where + std::string(header[*received_column]) + ": expected 0 or 1, got " + quoted(cell));
      (*log.received)[r] = cell == "1" ? 1 : 0;
    }
  }
  return log;
}

}  // namespace

LogData read_log_csv(const std::string& path, const std::optional<std::string>& columns) {
  Table table = read_table(path, columns, kStateTable);
  const Eigen::Index rows = table.signal.cols();
  LogData log;
  log.source = path;
  log.hash = std::move(table.hash);
  log.first_step = table.first_step;
  log.x = std::move(table.signal);
  log.u = table.u.leftCols(rows - 1);  // the last row's u and received are padding
  log.received.assign(table.received->begin(), table.received->end() - 1);
  return log;
}

OutputLogData read_output_log_csv(const std::string& path, const std::optional<std::string>& columns) {
  Table table = read_table(path, columns, kOutputTable);
  OutputLogData log;
  log.source = path;
  log.hash = std::move(table.hash);
  log.first_step = table.first_step;
  log.y = std::move(table.signal);
  log.u = std::move(table.u);
  log.received = std::move(table.received);
  return log;
}

bool is_output_log_csv(const std::string& path, const std::optional<std::string>& columns) {
  if (columns) {
    for (const std::string_view pair : split_commas(*columns)) {
      const std::size_t eq = pair.find('=');
      if (eq != std::string_view::npos && indexed_name(pair.substr(0, eq), 'y') > 0) return true;
    }
    return false;
  }
  std::unique_ptr<std::FILE, int (*)(std::FILE*)> file(std::fopen(path.c_str(), "rb"), &std::fclose);
  if (!file) return false;
  char buffer[4096];
  const std::size_t count = std::fread(buffer, 1, sizeof buffer, file.get());
  std::string_view first(buffer, count);
  first = first.substr(0, first.find('\n'));
  if (!first.empty() && first.back() == '\r') first.remove_suffix(1);
  const std::vector<std::string_view> header = split_commas(first);
  return header.size() >= 2 && header[0] == "k" && header[1] == "y1";
}

// ---- identification -------------------------------------------------------------------------

namespace {

/// r = x_{k+1} - Theta z_k for one transition; parameter block i is row i of Theta.
/// The Jacobian of r_i with respect to block i is -z_k^T, zero for the other blocks.
class TransitionResidual final : public ceres::CostFunction {
 public:
  TransitionResidual(const double* z, const double* x_next, int n, int p)
      : z_(z), x_next_(x_next), n_(n), p_(p) {
    set_num_residuals(n);
    for (int i = 0; i < n; ++i) mutable_parameter_block_sizes()->push_back(p);
  }

  bool Evaluate(double const* const* parameters, double* residuals, double** jacobians) const override {
    for (int i = 0; i < n_; ++i) {
      double prediction = 0;
      for (int j = 0; j < p_; ++j) prediction += parameters[i][j] * z_[j];
      residuals[i] = x_next_[i] - prediction;
    }
    if (jacobians) {
      for (int i = 0; i < n_; ++i) {
        if (!jacobians[i]) continue;
        double* J = jacobians[i];  // n x p, row-major
        std::fill(J, J + n_ * p_, 0.0);
        for (int j = 0; j < p_; ++j) J[i * p_ + j] = -z_[j];
      }
    }
    return true;
  }

 private:
  const double* z_;
  const double* x_next_;
  int n_, p_;
};

std::unique_ptr<ceres::LossFunction> make_loss(RobustLoss loss, double scale) {
  switch (loss) {
    case RobustLoss::kNone: return nullptr;
    case RobustLoss::kHuber: return std::make_unique<ceres::HuberLoss>(scale);
    case RobustLoss::kCauchy: return std::make_unique<ceres::CauchyLoss>(scale);
  }
  return nullptr;
}

/// One Ceres solve of the transitions' least-squares problem from `theta` (n x p,
/// row-major, updated in place). Returns Ceres' summary; `gradient_norm` receives
/// ||grad||_2 of the cost at the solution.
ceres::Solver::Summary solve_with_ceres(const Matrix& Zt, const Matrix& X1, const ceres::LossFunction* loss,
                                        int max_iterations, std::vector<double>& theta, double& gradient_norm) {
  const int n = static_cast<int>(X1.rows()), p = static_cast<int>(Zt.rows());
  const Eigen::Index K = X1.cols();
  ceres::Problem::Options problem_options;
  problem_options.loss_function_ownership = ceres::DO_NOT_TAKE_OWNERSHIP;
  ceres::Problem problem(problem_options);
  std::vector<double*> blocks;
  for (int i = 0; i < n; ++i) {
    blocks.push_back(theta.data() + static_cast<std::ptrdiff_t>(i) * p);
    problem.AddParameterBlock(blocks.back(), p);
  }
  for (Eigen::Index k = 0; k < K; ++k)
    problem.AddResidualBlock(new TransitionResidual(Zt.col(k).data(), X1.col(k).data(), n, p),
                             const_cast<ceres::LossFunction*>(loss), blocks);

  internal::CeresSettings settings;
  const std::int64_t jacobian_entries = static_cast<std::int64_t>(K) * n * n * p;
  settings.linear_solver = jacobian_entries <= kDenseQrEntries ? ceres::DENSE_QR : ceres::DENSE_NORMAL_CHOLESKY;
  settings.max_iterations = max_iterations;
  // The residuals are linear in Theta: the largest trust region (Ceres' maximum, 1e16)
  // makes the first Levenberg-Marquardt step the Gauss-Newton one, which solves ordinary
  // least squares up to the damping 1e-16; the next changes the cost by ~1e-15 relative.
  // A function tolerance of 1e-13 stops there (Ceres' default 1e-6 would stop far from
  // the optimum once a robust loss makes the problem nonlinear; one below round-off makes
  // Ceres try, and reject, steps that only move rounding errors).
  settings.initial_trust_region_radius = 1e16;
  settings.function_tolerance = internal::kIdentifyFunctionTolerance;
  settings.gradient_tolerance = internal::kIdentifyGradientTolerance;
  settings.parameter_tolerance = internal::kIdentifyParameterTolerance;
  const ceres::Solver::Summary summary = internal::solve_least_squares(problem, settings);

  ceres::Problem::EvaluateOptions evaluate;
  evaluate.parameter_blocks = blocks;
  double cost = 0;
  std::vector<double> gradient;
  problem.Evaluate(evaluate, &cost, nullptr, &gradient, nullptr);
  double squared = 0;
  for (const double g : gradient) squared += g * g;
  gradient_norm = std::sqrt(squared);
  return summary;
}

/// Columns of M scaled to unit norm (zero columns stay zero); `norms` receives the norms.
Matrix unit_columns(const Matrix& M, Vector& norms) {
  norms = M.colwise().norm().transpose();
  Matrix scaled = M;
  for (Eigen::Index j = 0; j < M.cols(); ++j)
    if (norms(j) > 0) scaled.col(j) /= norms(j);
  return scaled;
}

/// (M^T M)^{-1} from a column-pivoted QR of M with unit-norm columns; empty when M is
/// rank deficient at kRankTolerance. `rank` receives the numerical rank.
Matrix inverse_gram(const Matrix& M, Eigen::Index& rank) {
  Vector norms;
  const Matrix scaled = unit_columns(M, norms);
  Eigen::ColPivHouseholderQR<Matrix> qr(scaled);
  qr.setThreshold(kRankTolerance);
  rank = qr.rank();
  if (rank < M.cols() || (norms.array() == 0).any()) return Matrix();
  const Eigen::Index p = M.cols();
  const Matrix R = qr.matrixR().topLeftCorner(p, p).triangularView<Eigen::Upper>();
  const Matrix R_inverse = R.triangularView<Eigen::Upper>().solve(Matrix::Identity(p, p));
  // scaled = Q R P^T, so (scaled^T scaled)^{-1} = P R^{-1} R^{-T} P^T; then undo the scaling.
  const auto& P = qr.colsPermutation();
  Matrix inverse = P * (R_inverse * R_inverse.transpose()) * P.transpose();
  const Vector inverse_norms = norms.cwiseInverse();
  return inverse_norms.asDiagonal() * inverse * inverse_norms.asDiagonal();
}

void check_log(const LogData& log) {
  const Eigen::Index K = log.u.cols();
  if (log.x.rows() < 1) throw InputError("log.x", "expected at least one state (n >= 1), got 0 rows");
  if (log.u.rows() < 1) throw InputError("log.u", "expected at least one input (m >= 1), got 0 rows");
  if (log.x.cols() != K + 1)
    throw InputError("log.u", "expected one column per transition, K = " + std::to_string(log.x.cols() - 1) +
                                  " (x has K + 1 columns), got " + std::to_string(K));
  if (static_cast<Eigen::Index>(log.received.size()) != K)
    throw InputError("log.received", "expected one entry per transition (" + std::to_string(K) + "), got " +
                                         std::to_string(log.received.size()));
  if (!all_finite(log.x)) throw InputError("log.x", "must be finite (it has NaN or Inf entries)");
  if (!all_finite(log.u)) throw InputError("log.u", "must be finite (it has NaN or Inf entries)");
  for (std::size_t k = 0; k < log.received.size(); ++k)
    if (log.received[k] != 0 && log.received[k] != 1)
      throw InputError("log.received", "entry " + std::to_string(k) + ": expected 0 or 1, got " +
                                           std::to_string(log.received[k]));
}

}  // namespace

LossEstimate estimate_loss(const std::vector<int>& received, LossModel model, std::vector<std::string>& warnings) {
  if (model != LossModel::kBernoulli && model != LossModel::kMarkov)
    throw InputError("loss_model", "a log identifies bernoulli or markov losses, not " + std::string(to_string(model)));
  const std::int64_t K = static_cast<std::int64_t>(received.size());
  if (K < 1) throw InputError("log.received", "expected at least one entry");
  LossEstimate loss;
  loss.model = model;
  loss.steps = K;
  const auto off = [&received](std::int64_t k) { return received[static_cast<std::size_t>(k)] == 0; };
  for (std::int64_t k = 0; k < K; ++k) loss.off_steps += off(k) ? 1 : 0;
  loss.initial_off = off(0);
  const auto note_boundary = [&warnings](const std::string& what, double value, std::int64_t count) {
    if (value == 0 || value == 1)
      warnings.push_back(what + " is estimated at " + shown(value) + " from " + std::to_string(count) +
                         " steps: its binomial standard error is 0, which says nothing about its uncertainty");
  };
  if (model == LossModel::kBernoulli) {
    loss.p = static_cast<double>(loss.off_steps) / static_cast<double>(K);
    loss.p_se = std::sqrt(loss.p * (1 - loss.p) / static_cast<double>(K));
    note_boundary("p = P(OFF)", loss.p, K);
    return loss;
  }
  for (std::int64_t k = 0; k + 1 < K; ++k) {
    if (off(k)) {
      ++loss.off_pairs;
      loss.off_to_on += off(k + 1) ? 0 : 1;
    } else {
      ++loss.on_pairs;
      loss.on_to_off += off(k + 1) ? 1 : 0;
    }
  }
  if (loss.on_pairs == 0)
    throw InputError("loss", "markov: no ON step (received = 1) is followed by another logged step, so p = "
                             "P(ON -> OFF) cannot be estimated; use the bernoulli loss model (IdentificationOptions.loss_model) or a longer log");
  if (loss.off_pairs == 0)
    throw InputError("loss", "markov: no OFF step (received = 0) is followed by another logged step, so q = "
                             "P(OFF -> ON) cannot be estimated; use the bernoulli loss model (IdentificationOptions.loss_model) or a longer log");
  const double N_on = static_cast<double>(loss.on_pairs), N_off = static_cast<double>(loss.off_pairs);
  loss.p = static_cast<double>(loss.on_to_off) / N_on;
  loss.q = static_cast<double>(loss.off_to_on) / N_off;
  loss.p_se = std::sqrt(loss.p * (1 - loss.p) / N_on);
  loss.q_se = std::sqrt(*loss.q * (1 - *loss.q) / N_off);
  note_boundary("p = P(ON -> OFF)", loss.p, loss.on_pairs);
  note_boundary("q = P(OFF -> ON)", *loss.q, loss.off_pairs);
  return loss;
}

namespace {

std::optional<GainEstimate> estimate_gain(const LogData& log, std::vector<std::string>& warnings) {
  const int n = log.n(), m = log.m();
  std::vector<Eigen::Index> rows;
  for (std::size_t k = 0; k < log.received.size(); ++k)
    if (log.received[k] == 1) rows.push_back(static_cast<Eigen::Index>(k));
  const auto fallback = [&](const std::string& why) {
    warnings.push_back("no gain estimated: " + why + "; the written spec designs an LQR gain (Q = I, R = I)");
    return std::nullopt;
  };
  if (static_cast<int>(rows.size()) < n)
    return fallback(std::to_string(rows.size()) + " received steps, fewer than the n = " + std::to_string(n) +
                    " needed to fit u = -L x");
  Matrix X(static_cast<Eigen::Index>(rows.size()), n), U(static_cast<Eigen::Index>(rows.size()), m);
  for (std::size_t r = 0; r < rows.size(); ++r) {
    X.row(static_cast<Eigen::Index>(r)) = log.x.col(rows[r]).transpose();
    U.row(static_cast<Eigen::Index>(r)) = log.u.col(rows[r]).transpose();
  }
  Vector norms;
  const Matrix scaled = unit_columns(X, norms);
  Eigen::ColPivHouseholderQR<Matrix> qr(scaled);
  qr.setThreshold(kRankTolerance);
  if (qr.rank() < n || (norms.array() == 0).any())
    return fallback("the states of the received steps are rank deficient (rank " + std::to_string(qr.rank()) +
                    " < n = " + std::to_string(n) + ")");
  // X L^T = -U in the least-squares sense; scaled = X diag(norms)^{-1}.
  const Matrix Lt = norms.cwiseInverse().asDiagonal() * qr.solve(Matrix(-U));
  GainEstimate gain;
  gain.L = Lt.transpose();
  gain.rows = static_cast<std::int64_t>(rows.size());
  const double u_norm = U.norm();
  const Matrix E = U + X * Lt;
  gain.relative_residual = u_norm > 0 ? E.norm() / u_norm : 0.0;
  const double dof = static_cast<double>(rows.size()) - n;
  gain.residual_covariance = dof > 0 ? Matrix(symmetrize(E.transpose() * E / dof)) : Matrix::Zero(m, m);
  Eigen::Index rank = 0;
  gain.inverse_gram = inverse_gram(X, rank);
  return gain;
}

/// Wilson-Hilferty: a chi^2(k) statistic as an approximately standard normal z-score.
double chi_square_z(double statistic, double dof) {
  if (!(dof > 0)) return 0;
  const double c = 2 / (9 * dof);
  return (std::cbrt(statistic / dof) - (1 - c)) / std::sqrt(c);
}

/// The whiteness part of FullStateTest on the residuals (n x K). Each component is first
/// winsorized at kWinsorize robust standard deviations (1.4826 x the median absolute
/// residual): a glitched logged state is the response of one transition and the regressor
/// of the next, so it leaves two large residuals side by side that would look like
/// autocorrelation; missing states make the residuals autocorrelated throughout, which
/// clipping a few of them does not hide. For Gaussian white residuals 0.3 % are clipped.
void whiteness_test(const Matrix& residuals, FullStateTest& test) {
  constexpr double kWinsorize = 3;
  Matrix R = residuals;
  for (Eigen::Index i = 0; i < R.rows(); ++i) {
    std::vector<double> magnitudes(static_cast<std::size_t>(R.cols()));
    for (Eigen::Index k = 0; k < R.cols(); ++k) magnitudes[static_cast<std::size_t>(k)] = std::abs(R(i, k));
    const auto middle = magnitudes.begin() + static_cast<std::ptrdiff_t>(magnitudes.size() / 2);
    std::nth_element(magnitudes.begin(), middle, magnitudes.end());
    const double bound = kWinsorize * 1.4826 * *middle;
    if (bound > 0) R.row(i) = R.row(i).cwiseMax(-bound).cwiseMin(bound);
  }
  const Eigen::Index n = R.rows(), K = R.cols();
  const int lags = static_cast<int>(std::min<Eigen::Index>(kWhitenessLags, K / 4));
  if (lags < 1) return;
  const Matrix C0 = R * R.transpose() / static_cast<double>(K);
  const Eigen::LDLT<Matrix> ldlt(C0);
  if (ldlt.info() != Eigen::Success || !(ldlt.vectorD().array() > 0).all()) return;
  double Q = 0;
  for (int h = 1; h <= lags; ++h) {
    const Matrix Ch = R.rightCols(K - h) * R.leftCols(K - h).transpose() / static_cast<double>(K);
    const Matrix a = ldlt.solve(Ch), b = ldlt.solve(Matrix(Ch.transpose()));
    Q += (a * b).trace();  // tr(C0^-1 Ch C0^-1 Ch^T) = tr(Ch^T C0^-1 Ch C0^-1)
  }
  Q *= static_cast<double>(K);
  test.whiteness_statistic = Q;
  test.whiteness_dof = static_cast<int>(n * n * lags);
  test.whiteness_z = chi_square_z(Q, test.whiteness_dof);
}

/// The gain part of FullStateTest: does x_{k-1} help explain u_k beyond x_k?
void gain_lag_test(const LogData& log, FullStateTest& test) {
  const int n = log.n(), m = log.m();
  std::vector<Eigen::Index> rows;
  for (std::size_t k = 1; k < log.received.size(); ++k)
    if (log.received[k] == 1) rows.push_back(static_cast<Eigen::Index>(k));
  const Eigen::Index N = static_cast<Eigen::Index>(rows.size());
  if (N <= 2 * n + 1) return;
  Matrix X1(N, n), X2(N, 2 * n), U(N, m);
  for (Eigen::Index r = 0; r < N; ++r) {
    X1.row(r) = log.x.col(rows[r]).transpose();
    X2.row(r) << log.x.col(rows[r]).transpose(), log.x.col(rows[r] - 1).transpose();
    U.row(r) = log.u.col(rows[r]).transpose();
  }
  const auto rss = [&](const Matrix& X) {
    Vector norms;
    const Matrix scaled = unit_columns(X, norms);
    Eigen::ColPivHouseholderQR<Matrix> qr(scaled);
    qr.setThreshold(kRankTolerance);
    if (qr.rank() < X.cols()) return -1.0;
    return (U - scaled * qr.solve(U)).squaredNorm();
  };
  const double rss1 = rss(X1), rss2 = rss(X2);
  // An exact state feedback (residual at round-off) carries no evidence either way.
  if (rss1 < 0 || rss2 < 0 || rss1 <= internal::kExactFeedbackResidual * U.squaredNorm()) return;
  const double dof1 = static_cast<double>(n) * m, dof2 = static_cast<double>(N - 2 * n) * m;
  const double F = rss2 > 0 ? ((rss1 - rss2) / dof1) / (rss2 / dof2) : std::numeric_limits<double>::infinity();
  test.gain_lag_explained = std::max(0.0, (rss1 - rss2) / rss1);
  test.gain_lag_z = std::isfinite(F) ? chi_square_z(F * dof1, dof1) : 1e300;
}

/// Percentile of sorted values (linear interpolation).
double percentile(const std::vector<double>& sorted, double fraction) {
  if (sorted.empty()) return 0;
  const double position = fraction * static_cast<double>(sorted.size() - 1);
  const auto below = static_cast<std::size_t>(std::floor(position));
  const auto above = std::min(below + 1, sorted.size() - 1);
  return sorted[below] + (position - static_cast<double>(below)) * (sorted[above] - sorted[below]);
}

/// p* of (A, B, L); LQR with Q = I, R = I when L is empty; 0 when A - BL is not Schur.
double critical_p_of(const Matrix& A, const Matrix& B, const Matrix& L) {
  Matrix gain = L;
  if (gain.size() == 0) {
    try {
      gain = dlqr(A, B, Matrix::Identity(A.rows(), A.rows()), Matrix::Identity(B.cols(), B.cols())).L;
    } catch (const std::exception&) {
      return 0;  // not stabilizable (this draw): no gain, no tolerance
    }
  }
  const Matrix G = A - B * gain;
  if (!(spectral_radius(G) < 1)) return 0;
  return lyapunov::critical_loss_probability(A, G).critical_p;
}

std::string method_requested(RobustLoss loss, double scale) {
  if (loss == RobustLoss::kNone) return "least_squares";
  return std::string(to_string(loss)) + "(" + shown(scale) + ")";
}

}  // namespace

Identification identify(const LogData& log, const IdentificationOptions& options) {
  options.validate();
  check_log(log);
  const int n = log.n(), m = log.m(), p = n + m;
  const Eigen::Index K = log.u.cols();
  if (K <= p)
    throw InputError("log", std::to_string(K) + " transitions are too few: each of the n = " + std::to_string(n) +
                                " equations has n + m = " + std::to_string(p) +
                                " parameters and W needs K - (n + m) > 0 degrees of freedom");

  // Regressors z_k = [x_k; u_k] as columns (Ceres reads them in place), responses x_{k+1}.
  Matrix Zt(p, K);
  Zt.topRows(n) = log.x.leftCols(K);
  Zt.bottomRows(m) = log.u;
  const Matrix X1 = log.x.rightCols(K);
  const Matrix Z = Zt.transpose();

  Eigen::Index rank = 0;
  Matrix inverse = inverse_gram(Z, rank);
  if (inverse.size() == 0)
    throw InputError("log", "the regressors [x_k, u_k] have rank " + std::to_string(rank) + " < n + m = " +
                                std::to_string(p) +
                                ": A and B are not identifiable from this log (a loop that closes on every "
                                "step with u = -L x needs excitation: lost observations, dither or quantization)");

  Identification result;
  result.source = log.source;
  result.hash = log.hash;
  result.transitions = K;
  result.robust_loss = options.robust_loss;
  result.robust_scale = options.robust_scale;

  // Theta by Ceres: ordinary least squares from Theta = 0, then the robust loss (if any)
  // from the OLS solution.
  std::vector<double> theta(static_cast<std::size_t>(n) * p, 0.0);
  double gradient_norm = 0;
  ceres::Solver::Summary ceres_summary =
      solve_with_ceres(Zt, X1, nullptr, options.max_iterations, theta, gradient_norm);
  int iterations = internal::steps_taken(ceres_summary);
  double seconds = ceres_summary.total_time_in_seconds;
  const std::unique_ptr<ceres::LossFunction> loss = make_loss(options.robust_loss, options.robust_scale);
  if (loss && ceres_summary.IsSolutionUsable()) {
    ceres_summary = solve_with_ceres(Zt, X1, loss.get(), options.max_iterations, theta, gradient_norm);
    iterations += internal::steps_taken(ceres_summary);
    seconds += ceres_summary.total_time_in_seconds;
  }
  const Matrix Theta = Eigen::Map<const Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>>(
      theta.data(), n, p);
  Summary& summary = result.summary;
  summary.method_requested = method_requested(options.robust_loss, options.robust_scale);
  summary.method_used = std::string("ceres ") + ceres::LinearSolverTypeToString(ceres_summary.linear_solver_type_used);
  summary.termination = internal::termination_from_ceres(ceres_summary.termination_type);
  summary.message = ceres_summary.message;
  summary.iterations = iterations;
  summary.seconds = seconds;
  const double scale = X1.norm() * Z.norm();
  summary.relative_residual = scale > 0 ? gradient_norm / scale : gradient_norm;
  if (!all_finite(Theta))
    throw std::runtime_error("identify: Ceres returned non-finite parameters (" + ceres_summary.message + ")");
  if (!summary.converged())
    result.warnings.push_back("Ceres did not converge (" + std::string(to_string(summary.termination)) + ": " +
                              summary.message + "); the estimates are its last iterate");

  result.A = Theta.leftCols(n);
  result.B = Theta.rightCols(m);

  // Residuals, the (robust) weights rho'(s_k), W_hat and the standard errors.
  const Matrix residuals = X1 - Theta * Zt;  // n x K
  Vector weights = Vector::Ones(K);
  if (loss) {
    for (Eigen::Index k = 0; k < K; ++k) {
      double rho[3];
      loss->Evaluate(residuals.col(k).squaredNorm(), rho);
      weights(k) = rho[1];
    }
    const double effective = weights.sum() - p;
    if (!(effective > 0))
      throw InputError("IdentificationOptions.robust_scale", "too small: the robust weights rho'(s_k) sum to " + shown(weights.sum()) +
                                           " <= n + m = " + std::to_string(p) + ", so W cannot be estimated");
    inverse = inverse_gram(weights.cwiseSqrt().asDiagonal() * Z, rank);
    if (inverse.size() == 0)
      throw InputError("IdentificationOptions.robust_scale", "too small: the robust weights leave the regressors rank " +
                                           std::to_string(rank) + " < n + m = " + std::to_string(p));
  }
  result.W = symmetrize(residuals * weights.asDiagonal() * residuals.transpose() / (weights.sum() - p));
  result.P0 = result.W;
  Matrix se(n, p);
  for (int i = 0; i < n; ++i)
    for (int j = 0; j < p; ++j) se(i, j) = std::sqrt(std::max(0.0, result.W(i, i) * inverse(j, j)));
  result.A_se = se.leftCols(n);
  result.B_se = se.rightCols(m);

  result.loss = estimate_loss(log.received, options.loss_model, result.warnings);
  result.gain = estimate_gain(log, result.warnings);

  // Does the log hold the full state?
  FullStateTest& test = result.full_state;
  whiteness_test(residuals, test);
  gain_lag_test(log, test);
  if (test.whiteness_z > kFullStateZ) {
    test.passed = false;
    test.reason = "the state-equation residuals are not white (portmanteau Q = " + shown(test.whiteness_statistic) +
                  " on " + std::to_string(test.whiteness_dof) + " degrees of freedom, z = " + shown(test.whiteness_z) +
                  " > " + shown(kFullStateZ) + ")";
  }
  if (test.gain_lag_z && *test.gain_lag_z > kFullStateZ && *test.gain_lag_explained > 0.5) {
    test.passed = false;
    test.reason += std::string(test.reason.empty() ? "" : "; ") + "u is not explained by -L x of the logged columns: x_{k-1} explains " +
                   shown(100 * *test.gain_lag_explained) + " % of the rest (z = " + shown(*test.gain_lag_z) + ")";
  }
  if (!test.passed) {
    const std::string message = "the log does not seem to hold the full state (" + std::to_string(n) +
                                " logged state column" + (n == 1 ? "" : "s") + "): " + test.reason +
                                ". A model fitted to part of the state is wrong, and so is its p*. Log every "
                                "state, or set IdentificationOptions.allow_partial_state to identify it anyway";
    if (!options.allow_partial_state) throw InputError("log", message);
    result.warnings.insert(result.warnings.begin(), "PARTIAL STATE: " + message.substr(0, message.find(". Log every")) +
                                                        "; identified anyway (IdentificationOptions.allow_partial_state): do not trust "
                                                        "this model or its p*");
  }

  // p* with a parametric bootstrap interval.
  if (options.bootstrap_draws > 0) {
    CriticalPEstimate estimate;
    const Matrix L_hat = result.gain ? result.gain->L : Matrix();
    estimate.estimate = critical_p_of(result.A, result.B, L_hat);
    std::mt19937_64 rng(options.bootstrap_seed);
    std::normal_distribution<double> normal;
    const auto cholesky = [](const Matrix& M) {
      // PSD square root by eigendecomposition (W or Sigma_e may be singular).
      const Eigen::SelfAdjointEigenSolver<Matrix> es(symmetrize(M));
      return Matrix(es.eigenvectors() * es.eigenvalues().cwiseMax(0.0).cwiseSqrt().asDiagonal());
    };
    const Matrix LW = cholesky(result.W), LZ = cholesky(inverse);
    Matrix LE, LX;
    if (result.gain && result.gain->inverse_gram.size() > 0) {
      LE = cholesky(result.gain->residual_covariance);
      LX = cholesky(result.gain->inverse_gram);
    }
    std::vector<double> draws;
    draws.reserve(static_cast<std::size_t>(options.bootstrap_draws));
    const auto standard = [&](Eigen::Index rows, Eigen::Index cols) {
      Matrix N(rows, cols);
      for (Eigen::Index j = 0; j < cols; ++j)
        for (Eigen::Index i = 0; i < rows; ++i) N(i, j) = normal(rng);
      return N;
    };
    for (int d = 0; d < options.bootstrap_draws; ++d) {
      const Matrix theta = Theta + LW * standard(n, p) * LZ.transpose();
      Matrix L = L_hat;
      if (LE.size() > 0) L = L_hat + LE * standard(m, n) * LX.transpose();
      draws.push_back(critical_p_of(theta.leftCols(n), theta.rightCols(m), L));
    }
    std::sort(draws.begin(), draws.end());
    double mean = 0, squares = 0;
    for (const double v : draws) mean += v;
    mean /= static_cast<double>(draws.size());
    for (const double v : draws) squares += (v - mean) * (v - mean);
    estimate.standard_error = draws.size() > 1 ? std::sqrt(squares / static_cast<double>(draws.size() - 1)) : 0.0;
    estimate.lower = std::min(estimate.estimate, percentile(draws, 0.025));
    estimate.upper = std::max(estimate.estimate, percentile(draws, 0.975));
    estimate.draws = options.bootstrap_draws;
    estimate.method = "parametric bootstrap, " + std::to_string(options.bootstrap_draws) + " draws of (A, B, L) from "
                      "their least-squares sampling law, seed " + std::to_string(options.bootstrap_seed) +
                      "; 2.5 and 97.5 percentiles";
    result.critical_p = estimate;
  }
  return result;
}

// ---- the spec ---------------------------------------------------------------------------

nlohmann::json identified_spec(const Identification& id, const std::string& name) {
  using nlohmann::json;
  const int n = static_cast<int>(id.A.rows()), m = static_cast<int>(id.B.cols());
  std::ostringstream description;
  description << "Identified by covop (design::identify) from "
              << (id.source.empty() ? std::string("a log built in code") : "'" + id.source + "'")
              << (id.hash.empty() ? "" : " (" + id.hash + ")") << ", " << id.transitions
              << " transitions. A, B: " << (id.robust_loss == RobustLoss::kNone ? "least squares" : id.summary.method_requested + " robust fit")
              << " of x_{k+1} on [x_k, u_k] (" << id.summary.method_used << "). W: residual covariance / (K - (n + m))"
              << (id.robust_loss == RobustLoss::kNone ? "" : ", robust-weighted") << ". P0 = W (the initial covariance "
              << "is not identifiable from one trajectory). Loss: " << to_string(id.loss.model) << ", p = "
              << shown(id.loss.p) << " +- " << shown(id.loss.p_se);
  if (id.loss.q) description << ", q = " << shown(*id.loss.q) << " +- " << shown(*id.loss.q_se) << ", pi0 stationary";
  description << " (1 SE). Gain: ";
  if (id.gain)
    description << "least squares of u = -L x over " << id.gain->rows << " received steps (relative residual "
                << shown(id.gain->relative_residual) << ")";
  else
    description << "not identifiable from the log, LQR with Q = I, R = I instead";
  description << ". Channel capacity is not identifiable from a log: infinite.";

  json plant = {{"A", matrix_to_json(id.A)}, {"B", matrix_to_json(id.B)}, {"W", matrix_to_json(id.W)},
                {"P0", matrix_to_json(id.P0)}};
  json gain = id.gain ? json{{"L", matrix_to_json(id.gain->L)}}
                      : json{{"lqr", {{"Q", matrix_to_json(Matrix::Identity(n, n))},
                                      {"R", matrix_to_json(Matrix::Identity(m, m))}}}};
  json loss = {{"model", std::string(to_string(id.loss.model))}, {"p", finite_number(id.loss.p, "loss.p")}};
  if (id.loss.q) loss["q"] = finite_number(*id.loss.q, "loss.q");
  json document = {{"name", name},
                   {"description", description.str()},
                   {"plant", plant},
                   {"gain", gain},
                   {"loss", loss},
                   {"channel", {{"capacity_bits", "inf"}}}};
  try {
    parse_spec(document);
  } catch (const InputError& error) {
    throw std::logic_error(std::string("identified_spec: the identified spec fails validation: ") + error.what());
  }
  return document;
}

}  // namespace covop::design
