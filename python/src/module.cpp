// The compiled half of `import covop` (python/covop/ is the other): the same C++ entry
// points the command-line program runs, taking a spec as a Python dict and returning the
// documents the CLI prints with --json as Python dicts. Conversions walk the objects
// directly (no JSON text in between); the computations run with the GIL released, so
// Python threads run them concurrently. docs/python.md describes the package.
#include <algorithm>
#include <atomic>
#include <chrono>
#include <cmath>
#include <filesystem>
#include <exception>
#include <map>
#include <mutex>
#include <thread>
#include <vector>
#include <limits>
#include <optional>
#include <string>

#include <pybind11/complex.h>
#include <pybind11/eigen.h>
#include <pybind11/pybind11.h>
#include <pybind11/stl.h>

#include <nlohmann/json.hpp>

#include "analyze.hpp"
#include "cli_common.hpp"
#include "design.hpp"
#include "simulate.hpp"
#include "verify.hpp"
#include "covop/core/errors.hpp"
#include "covop/core/json_io.hpp"
#include "covop/core/spec.hpp"
#include "covop/core/text.hpp"
#include "covop/core/version.hpp"
#include "covop/design/dare.hpp"
#include "covop/design/loop.hpp"
#include "covop/lyapunov/generalized.hpp"
#include "covop/lyapunov/jump.hpp"
#include "covop/lyapunov/operator.hpp"
#include "covop/lyapunov/stability.hpp"

namespace py = pybind11;
using nlohmann::json;

namespace {

PyObject* input_error_type = nullptr;

/// A Python object as JSON: dict (str keys), list, tuple, str, bool, int, float, None.
/// Infinite floats become "inf" / "-inf" (the spec's spelling of an infinite capacity);
/// NaN is refused naming the path.
json to_json(const py::handle& value, const std::string& path) {
  if (value.is_none()) return nullptr;
  if (py::isinstance<py::bool_>(value)) return value.cast<bool>();
  if (py::isinstance<py::int_>(value)) return value.cast<long long>();
  if (py::isinstance<py::float_>(value)) {
    const double v = value.cast<double>();
    if (std::isnan(v)) throw covop::InputError(path, "expected a number, got nan");
    if (std::isinf(v)) return v > 0 ? "inf" : "-inf";
    return v;
  }
  if (py::isinstance<py::str>(value)) return value.cast<std::string>();
  if (py::isinstance<py::dict>(value)) {
    json out = json::object();
    for (const auto& [key, item] : value.cast<py::dict>()) {
      if (!py::isinstance<py::str>(key)) throw covop::InputError(path, "keys must be strings");
      const std::string k = key.cast<std::string>();
      out[k] = to_json(item, path.empty() ? k : path + "." + k);
    }
    return out;
  }
  if (py::isinstance<py::list>(value) || py::isinstance<py::tuple>(value)) {
    json out = json::array();
    std::size_t i = 0;
    for (const auto& item : value) out.push_back(to_json(item, path + "[" + std::to_string(i++) + "]"));
    return out;
  }
  throw covop::InputError(path.empty() ? "spec" : path,
                          "expected a number, string, list or dict, got " +
                              py::str(py::type::handle_of(value).attr("__name__")).cast<std::string>());
}

py::object to_python(const json& value) {
  switch (value.type()) {
    case json::value_t::null: return py::none();
    case json::value_t::boolean: return py::bool_(value.get<bool>());
    case json::value_t::number_integer: return py::int_(value.get<long long>());
    case json::value_t::number_unsigned: return py::int_(value.get<unsigned long long>());
    case json::value_t::number_float: return py::float_(value.get<double>());
    case json::value_t::string: return py::str(value.get<std::string>());
    case json::value_t::array: {
      py::list out;
      for (const json& item : value) out.append(to_python(item));
      return out;
    }
    case json::value_t::object: {
      py::dict out;
      for (auto it = value.begin(); it != value.end(); ++it) out[py::str(it.key())] = to_python(it.value());
      return out;
    }
    default: return py::none();
  }
}

/// A spec document read as covop reads a file (the same parser and checks), with a
/// provenance path "<python>" and the hash of its canonical JSON text.
covop::SpecFile spec_file(const json& document) {
  covop::SpecFile file;
  file.spec = covop::parse_spec(document);
  file.path = "<python>";
  file.hash = covop::content_hash(document.dump());
  return file;
}

covop::SpecFile spec_file(const py::dict& spec) { return spec_file(to_json(spec, "")); }

/// A spec file's document as the CLI reads it (comments allowed, the same errors, field
/// "spec"), with the file's stem as its name when it has none (as the CLI names it).
py::dict read_spec(const std::string& path) {
  json document = covop::parse_json_document(covop::read_document_file(path, "spec"), "spec");
  if (document.is_object() && !document.contains("name"))
    document["name"] = covop::printable_text(std::filesystem::path(path).stem().string(), covop::kMaxNameBytes);
  return to_python(document);
}

py::dict analyze(const py::dict& spec, const std::optional<std::string>& along) {
  covop::SpecFile file = spec_file(spec);
  json out;
  {
    py::gil_scoped_release release;
    out = covop::app::analysis_to_json(covop::app::run_analysis(std::move(file), along));
  }
  return to_python(out);
}

/// The bridge from a run's progress reports (on the thread that called in, with the GIL
/// released) to Python: each report takes the GIL, runs the signal handlers (Ctrl-C raises
/// KeyboardInterrupt there) and the caller's callback; an exception from either sets the
/// run's stop flag, and is raised again once the run has stopped.
struct Interruptible {
  py::object callback;
  std::atomic<bool> stop{false};
  std::optional<py::error_already_set> error;

  void report(double fraction) {
    if (stop.load()) return;
    py::gil_scoped_acquire acquire;
    try {
      if (PyErr_CheckSignals() != 0) throw py::error_already_set();
      if (!callback.is_none()) callback(fraction);
    } catch (py::error_already_set& e) {
      error.emplace(std::move(e));
      stop.store(true);
    }
  }
};

py::dict simulate(const py::dict& spec, const std::string& estimator, std::optional<std::int64_t> trajectories,
                  std::optional<std::int64_t> steps, std::optional<std::uint64_t> seed, int threads,
                  const std::optional<std::string>& quantizer, const std::optional<std::string>& record,
                  const std::string& on_loss, const py::object& progress) {
  covop::SpecFile file = spec_file(spec);
  covop::app::SimulateOptions o;
  o.spec = "<python>";
  o.estimator = covop::monte_carlo_estimator_from_string(estimator, "--estimator");  // the CLI's flag and message
  o.trajectories = trajectories;
  o.steps = steps;
  o.seed = seed;
  o.threads = threads;
  o.quantizer = quantizer;
  o.record = record;
  o.on_loss = on_loss;
  o.quiet = true;
  o.files = false;
  Interruptible interrupt;
  interrupt.callback = progress;
  covop::app::SimulateSetup setup = covop::app::prepare_simulation(o, std::move(file));
  setup.progress = [&interrupt](double fraction) { interrupt.report(fraction); };
  setup.cancel = &interrupt.stop;
  json out;
  try {
    py::gil_scoped_release release;
    out = covop::app::simulate_document(setup);
  } catch (const covop::Cancelled&) {
    if (interrupt.error) throw std::move(*interrupt.error);
    throw;
  }
  return to_python(out);
}

py::dict design(const py::dict& spec, const std::string& objective, double delta, std::optional<double> p_required,
                int max_evaluations, std::optional<double> margin, double cost_factor,
                const std::optional<std::string>& along, const py::object& progress) {
  covop::SpecFile file = spec_file(spec);
  covop::app::DesignCommandOptions o;
  o.spec = "<python>";
  o.objective = objective;
  o.delta = delta;
  o.p_required = p_required;
  o.max_evaluations = max_evaluations;
  o.margin = margin;
  o.cost_factor = cost_factor;
  o.along = along;
  Interruptible interrupt;
  interrupt.callback = progress;
  o.progress = [&interrupt](double fraction) {
    interrupt.report(fraction);
    if (interrupt.stop.load()) throw covop::Cancelled("design cancelled");
  };
  json out;
  try {
    py::gil_scoped_release release;
    out = covop::app::design_document(o, std::move(file));
  } catch (const covop::Cancelled&) {
    if (interrupt.error) throw std::move(*interrupt.error);
    throw;
  }
  return to_python(out);
}

/// rho of the loop's jump system on the grid of one or two loss parameter paths.
py::dict region(const py::dict& spec, const std::string& x, const std::optional<std::string>& y, int grid,
                const py::object& progress) {
  covop::SpecFile file = spec_file(spec);
  if (grid < 1 || grid > 2000) throw covop::InputError("grid", "must be in [1, 2000], got " + std::to_string(grid));
  const covop::design::Loop loop = covop::design::resolve_loop(file.spec);
  loop.family(x, "x");  // validates the paths, naming the allowed ones
  if (y) {
    loop.family(*y, "y");
    if (*y == x) throw covop::InputError("y", "must differ from x (" + x + ")");
  }
  const int rows = grid + 1, cols = y ? grid + 1 : 1;
  std::vector<double> rho(static_cast<std::size_t>(rows * cols));
  Interruptible interrupt;
  interrupt.callback = progress;
  {
    py::gil_scoped_release release;
    for (int i = 0; i < rows; ++i) {
      interrupt.report(double(i) / rows);
      if (interrupt.stop.load()) break;
      for (int j = 0; j < cols; ++j) {
        covop::NetworkSpec at = loop.network.with(x, double(i) / grid);
        if (y) at = at.with(*y, double(j) / grid);
        const covop::lyapunov::SpectralRadius r = covop::lyapunov::jump_spectral_radius(loop.jump_system(at));
        rho[static_cast<std::size_t>(i * cols + j)] = r.summary.converged() ? r.value : std::nan("");
      }
    }
  }
  if (interrupt.error) throw std::move(*interrupt.error);
  py::dict out;
  std::vector<double> axis(static_cast<std::size_t>(rows));
  for (int i = 0; i < rows; ++i) axis[static_cast<std::size_t>(i)] = double(i) / grid;
  out["x"] = x;
  out["y"] = y ? py::object(py::str(*y)) : py::object(py::none());
  out["grid"] = axis;
  out["rho"] = rho;
  out["shape"] = py::make_tuple(rows, cols);
  return out;
}

py::tuple dare(const covop::Matrix& A, const covop::Matrix& B, const covop::Matrix& Q, const covop::Matrix& R) {
  covop::design::DareResult r;
  {
    py::gil_scoped_release release;
    r = covop::design::dare(A, B, Q, R);
  }
  if (!r.summary.converged())
    throw std::runtime_error("dare: " + r.summary.brief());
  return py::make_tuple(r.S, r.L, r.closed_loop_eigenvalues);
}

/// `covop verify BATCH --json`'s points and counts, without its files: a batch file's path,
/// or a batch document (inline specs; relative spec paths against the working folder).
py::dict verify(const py::object& batch_or_path, int threads, bool auto_steps, const py::object& progress) {
  if (threads < 1 || threads > 256) throw covop::InputError("threads", "must be in [1, 256]");
  covop::app::Batch batch;
  if (py::isinstance<py::str>(batch_or_path)) {
    batch = covop::app::load_batch(batch_or_path.cast<std::string>());
  } else {
    if (!py::isinstance<py::dict>(batch_or_path)) throw covop::InputError("batch", "expected a dict or a path");
    const std::string text = to_json(batch_or_path, "").dump();
    covop::app::Batch given;
    given.path = "<python>";
    given.hash = covop::content_hash(text);
    batch = covop::app::parse_batch(text, given);
  }
  batch.auto_steps = auto_steps;
  const std::vector<covop::app::PointSpec> points = covop::app::expand_points(batch);
  std::vector<json> results(points.size());
  Interruptible interrupt;
  interrupt.callback = progress;
  {
    py::gil_scoped_release release;
    std::atomic<std::size_t> next{0}, done{0};
    std::exception_ptr failure;
    std::mutex failure_mutex;
    // Progress and the stop request from the calling thread, after each of its points.
    const auto worker = [&](bool calling) {
      for (std::size_t i = next++; i < points.size() && !interrupt.stop.load(); i = next++) {
        try {
          results[i] = covop::app::evaluate_point(batch, points[i], 1);
        } catch (...) {
          std::lock_guard lock(failure_mutex);
          if (!failure) failure = std::current_exception();
        }
        const std::size_t finished = ++done;
        if (calling) interrupt.report(double(finished) / points.size());
      }
    };
    std::vector<std::thread> pool;
    for (int t = 1; t < threads; ++t) pool.emplace_back(worker, false);
    worker(true);
    for (auto& t : pool) t.join();
    if (failure) std::rethrow_exception(failure);
  }
  if (interrupt.error) throw std::move(*interrupt.error);
  std::map<std::string, int> counts;
  for (const covop::app::Classification c : covop::app::kClassifications) counts[std::string(to_string(c))] = 0;
  json ordered = json::array(), timing = json::array();
  for (json& pt : results) {
    timing.push_back({{"index", pt["index"]}, {"seconds", pt["seconds"]}});
    pt.erase("seconds");
    ++counts[pt["classification"].get<std::string>()];
    ordered.push_back(std::move(pt));
  }
  const json doc = {{"covop_version", covop::kVersion}, {"command", "verify"}, {"batch_path", batch.path},
                    {"batch_hash", batch.hash}, {"estimator", std::string(to_string(batch.estimator))},
                    {"trajectories", batch.trajectories},
                    {"steps", batch.steps}, {"seed", batch.seed}, {"points", ordered}, {"counts", counts},
                    {"timing", {{"threads", threads}, {"points", timing}}}};
  return to_python(doc);
}

/// The paper loop's steady state P = p A P A' + (1 - p) G P G' + W by a chosen method
/// (covop lyapunov's solvers): {"P": matrix or None, "summary": {...}}.
py::dict steady_state(const py::dict& spec, const std::string& method_name) {
  covop::SpecFile file = spec_file(spec);
  const covop::lyapunov::GeneralizedMethod method =
      covop::lyapunov::generalized_method_from_string(method_name, "method");
  const covop::Spec& s = file.spec;
  if (!s.loss || s.loss->model != covop::LossModel::kBernoulli || s.network || s.estimator)
    throw covop::InputError("method", "a method other than 'auto' solves the paper loop's Bernoulli equation; this "
                                      "loop is not one (method 'auto' gives any loop's steady state)");
  const covop::design::Loop loop = covop::design::resolve_loop(s);
  py::dict out;
  covop::lyapunov::GeneralizedSolution solution;
  bool stable = false;
  {
    py::gil_scoped_release release;
    const covop::lyapunov::BernoulliOperator op(s.plant.A, s.plant.A - s.plant.B * loop.gain.L, s.loss->p);
    const covop::lyapunov::SpectralRadius rho = covop::lyapunov::spectral_radius(op);
    stable = rho.summary.converged() && rho.value < 1.0;
    if (stable) {
      covop::lyapunov::GeneralizedOptions options;
      options.method = method;
      solution = covop::lyapunov::solve_generalized_lyapunov(op, s.plant.W, options);
    }
  }
  if (stable && solution.P.size() > 0) out["P"] = solution.P;
  else out["P"] = py::none();
  out["method"] = solution.summary.method_used;
  out["termination"] = std::string(covop::to_string(solution.summary.termination));
  out["relative_residual"] = solution.summary.relative_residual;
  return out;
}

void check_spec(const py::dict& spec) { (void)spec_file(spec); }

/// The in-process time of `covop analyze --json` on this spec (its parse, analysis and JSON
/// document, no process start or file read): the median of `repeat` runs, in seconds. The
/// yardstick of the binding's overhead.
double analyze_seconds(const py::dict& spec, int repeat) {
  const json document = to_json(spec, "");
  std::vector<double> times;
  py::gil_scoped_release release;
  for (int r = 0; r < std::max(1, repeat); ++r) {
    const auto start = std::chrono::steady_clock::now();
    const json out = covop::app::analysis_to_json(covop::app::run_analysis(spec_file(document)));
    times.push_back(std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count());
    if (out.is_null()) break;
  }
  std::sort(times.begin(), times.end());
  return times[times.size() / 2];
}

}  // namespace

PYBIND11_MODULE(_covop, m) {
  m.doc() = "covop's compiled core; use the covop package";
  m.attr("__version__") = covop::kVersion;
  input_error_type = PyErr_NewException("covop.InputError", PyExc_ValueError, nullptr);
  m.attr("InputError") = py::handle(input_error_type);
  py::register_exception_translator([](std::exception_ptr p) {
    try {
      if (p) std::rethrow_exception(p);
    } catch (const covop::InputError& e) {
      // The keyword arguments are the CLI's options, and errors read as the CLI's: a library
      // option (DesignOptions.margin) is named by its flag (--margin), as in docs/python.md.
      const std::string field = covop::app::cli_wording(e.field()), rule = covop::app::cli_wording(e.rule());
      py::object error = py::reinterpret_borrow<py::object>(input_error_type)(py::str(field + ": " + rule));
      error.attr("field") = py::str(field);
      error.attr("rule") = py::str(rule);
      PyErr_SetObject(input_error_type, error.ptr());
    }
  });
  m.def("analyze", &analyze, py::arg("spec"), py::arg("along") = py::none());
  m.def("simulate", &simulate, py::arg("spec"), py::arg("estimator") = "plain", py::arg("trajectories") = py::none(),
        py::arg("steps") = py::none(), py::arg("seed") = py::none(), py::arg("threads") = 1,
        py::arg("quantizer") = py::none(), py::arg("record") = py::none(), py::arg("on_loss") = "zero",
        py::arg("progress") = py::none());
  m.def("design", &design, py::arg("spec"), py::arg("objective") = "lqr", py::arg("delta") = 0.01,
        py::arg("p_required") = py::none(), py::arg("max_evaluations") = 4000, py::arg("margin") = py::none(),
        py::arg("cost_factor") = 10.0, py::arg("along") = py::none(), py::arg("progress") = py::none());
  m.def("region", &region, py::arg("spec"), py::arg("x"), py::arg("y") = py::none(), py::arg("grid") = 50,
        py::arg("progress") = py::none());
  m.def("dare", &dare, py::arg("A"), py::arg("B"), py::arg("Q"), py::arg("R"));
  m.def("check_spec", &check_spec, py::arg("spec"));
  m.def("read_spec", &read_spec, py::arg("path"));
  m.def("steady_state", &steady_state, py::arg("spec"), py::arg("method"));
  m.def("verify", &verify, py::arg("batch"), py::arg("threads") = 1, py::arg("auto_steps") = false,
        py::arg("progress") = py::none());
  m.def("analyze_seconds", &analyze_seconds, py::arg("spec"), py::arg("repeat") = 20);
}
