// Tests of core/spec: defaults, the example files, and one test per documented throw
// (each checks the field and a key part of the rule).
#include <gtest/gtest.h>

#include <cstdint>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <limits>
#include <string>
#include <variant>

#include <unistd.h>  // getpid, for unique temp file names

#include "covop/core/errors.hpp"
#include "covop/core/json_io.hpp"
#include "covop/core/spec.hpp"
#include "support/tolerances.hpp"

namespace covop {
namespace {

using nlohmann::json;
using covop::testing::kDiscretizedClosedForm;
using covop::testing::kFewRoundings;

constexpr double kInf = std::numeric_limits<double>::infinity();
/// The channel's step-size epsilon: model.hpp's default and the paper example's value (an input).
constexpr double kDefaultStepEpsilon = 1e-6;

/// A valid 2-state, 1-input spec with nothing optional.
json Minimal() {
  return json::parse(R"({ "plant": { "A": [[1.2, 1.0], [0.0, 1.1]], "B": [[0.0], [1.0]] } })");
}

/// Minimal() with `value` at the JSON pointer `where` ("/loss", "/plant/W").
json With(const std::string& where, json value) {
  json document = Minimal();
  document[json::json_pointer(where)] = std::move(value);
  return document;
}

bool Same(const Matrix& a, const Matrix& b) {
  return a.rows() == b.rows() && a.cols() == b.cols() && a == b;
}

::testing::AssertionResult HasError(const InputError& error, const std::string& field,
                                  const std::string& part) {
  if (error.field() != field) {
    return ::testing::AssertionFailure() << "expected field '" << field << "', got " << error.what();
  }
  if (error.rule().find(part) == std::string::npos) {
    return ::testing::AssertionFailure() << "rule lacks '" << part << "': " << error.what();
  }
  return ::testing::AssertionSuccess();
}

::testing::AssertionResult Rejects(const json& document, const std::string& field,
                                 const std::string& part) {
  try {
    parse_spec(document);
  } catch (const InputError& error) {
    return HasError(error, field, part);
  }
  return ::testing::AssertionFailure() << "no InputError for " << document.dump();
}

/// A file under the system temp directory, removed at the end of the test.
class TempFile {
 public:
  TempFile(const std::string& stem, const std::string& contents)
      : path_(std::filesystem::temp_directory_path() /
              ("covop-test-" + std::to_string(::getpid()) + "-" + stem + ".json")) {
    std::ofstream(path_, std::ios::binary) << contents;
  }
  ~TempFile() { std::filesystem::remove(path_); }
  std::string path() const { return path_.string(); }

 private:
  std::filesystem::path path_;
};

::testing::AssertionResult FileRejected(const std::string& path, const std::string& field,
                                      const std::string& part) {
  try {
    load_spec_file(path);
  } catch (const InputError& error) {
    return HasError(error, field, part);
  }
  return ::testing::AssertionFailure() << "no InputError for " << path;
}

std::string Example(const std::string& name) {
  return std::string(COVOP_EXAMPLES_DIR) + "/" + name + ".json";
}

// ---- model.hpp helpers -------------------------------------------------------------------

TEST(SpecModel, EnumNames) {
  EXPECT_EQ(to_string(GainSpec::Source::kGiven), "given");
  EXPECT_EQ(to_string(GainSpec::Source::kLqr), "lqr");
  for (const auto kind : {QuantizerKind::kIdeal, QuantizerKind::kFinite, QuantizerKind::kZoom}) {
    EXPECT_EQ(quantizer_from_string(to_string(kind), "--quantizer"), kind);
  }
  EXPECT_EQ(to_string(QuantizerKind::kZoom), "zoom");
}

TEST(SpecModel, UnknownQuantizerName) {
  try {
    quantizer_from_string("perfect", "--quantizer");
    ADD_FAILURE() << "no InputError";
  } catch (const InputError& error) {
    EXPECT_EQ(std::string(error.what()),
              "--quantizer: unknown quantizer 'perfect' (allowed: ideal, finite, zoom)");
  }
}

TEST(SpecModel, MarkovProbabilities) {
  // Stationary P(OFF) = p / (p + q) = 0.1 / 0.7 (the left Perron vector of T).
  const LossSpec markov = LossSpec::markov(0.1, 0.6);
  EXPECT_NEAR(markov.stationary_loss_probability(), 0.1 / 0.7, kFewRoundings);
  EXPECT_NEAR(markov.initial_loss_probability(), 0.1 / 0.7, kFewRoundings);
  EXPECT_EQ(LossSpec::markov(0.1, 0.6, 0.0).initial_loss_probability(), 0.0);  // pi0 wins
  EXPECT_EQ(LossSpec::bernoulli(0.3).stationary_loss_probability(), 0.3);
}

TEST(SpecModel, FrozenChainStaysWhereItStarts) {
  // T = I has no unique stationary law: the chain keeps its initial state forever.
  EXPECT_EQ(LossSpec::markov(0.0, 0.0, 1.0).stationary_loss_probability(), 1.0);
  EXPECT_EQ(LossSpec::markov(0.0, 0.0, 0.0).stationary_loss_probability(), 0.0);
}

TEST(SpecModel, LossModelNames) {
  for (const LossModel m : {LossModel::kBernoulli, LossModel::kMarkov, LossModel::kGilbertElliott, LossModel::kChain})
    EXPECT_EQ(loss_model_from_string(to_string(m), "f"), m);
  try {
    loss_model_from_string("chain", "--model", {LossModel::kBernoulli, LossModel::kMarkov});
    ADD_FAILURE() << "no InputError for a model outside the allowed ones";
  } catch (const InputError& error) {
    EXPECT_TRUE(HasError(error, "--model", "unknown model 'chain' (allowed: bernoulli, markov)"));
  }
}

TEST(SpecOutputFeedback, MeasurementNoiseAndEstimator) {
  // plant.V defaults to I with C; it must be symmetric positive definite and needs C.
  const Spec with_c = parse_spec(With("/plant/C", json::parse("[[1, 0]]")));
  EXPECT_EQ(with_c.plant.V, Matrix::Identity(1, 1));
  EXPECT_FALSE(with_c.estimator.has_value());
  EXPECT_TRUE(Rejects(With("/plant/V", json::parse("[[1]]")), "plant.V", "needs plant.C"));
  json doc = With("/plant/C", json::parse("[[1, 0]]"));
  doc["plant"]["V"] = json::parse("[[0]]");
  EXPECT_TRUE(Rejects(doc, "plant.V", "positive definite (smallest eigenvalue 0"));
  doc["plant"]["V"] = json::parse("[[2]]");
  doc["estimator"] = {{"type", "kalman"}};
  const Spec kalman = parse_spec(doc);
  EXPECT_EQ(kalman.plant.V(0, 0), 2.0);
  ASSERT_TRUE(kalman.estimator.has_value());
  EXPECT_EQ(kalman.estimator->type, EstimatorSpec::Type::kKalman);
  // The estimator needs C, a zero D, and a known type.
  EXPECT_TRUE(Rejects(With("/estimator", json{{"type", "kalman"}}), "estimator", "needs plant.C"));
  doc["estimator"] = {{"type", "luenberger"}};
  EXPECT_TRUE(Rejects(doc, "estimator.type", "unknown estimator 'luenberger' (allowed: kalman, fixed-gain)"));
  // fixed-gain: K an n x p matrix or "kalman"; the shorthand loss becomes the sensor link.
  doc["estimator"] = {{"type", "fixed-gain"}, {"K", json::parse("[[1], [2]]")}};
  doc["loss"] = {{"model", "bernoulli"}, {"p", 0.2}};
  const Spec fixed = parse_spec(doc);
  ASSERT_TRUE(fixed.estimator.has_value());
  EXPECT_EQ(fixed.estimator->type, EstimatorSpec::Type::kFixedGain);
  EXPECT_EQ(fixed.estimator->K(1, 0), 2.0);
  EXPECT_FALSE(fixed.loss.has_value());
  ASSERT_TRUE(fixed.network.has_value());
  EXPECT_EQ(fixed.network->sensor.loss.p, 0.2);
  doc["estimator"]["K"] = json::parse("[[1, 2]]");
  EXPECT_TRUE(Rejects(doc, "estimator.K", "n x p"));
  doc["estimator"]["K"] = "luenberger";
  EXPECT_TRUE(Rejects(doc, "estimator.K", "\"kalman\""));
  doc["estimator"] = {{"type", "kalman"}, {"K", "kalman"}};
  EXPECT_TRUE(Rejects(doc, "estimator.K", "not used by the kalman estimator"));
  doc.erase("loss");
  doc["estimator"] = {{"type", "kalman"}};
  doc["plant"]["D"] = json::parse("[[0.5]]");
  EXPECT_TRUE(Rejects(doc, "plant.D", "must be zero with an estimator"));
}

TEST(SpecModel, LossToJsonReadsBack) {
  // Every model written in the spec's form parses to the same LossSpec.
  LossSpec chain;
  chain.model = LossModel::kChain;
  chain.transition = (Matrix(3, 3) << 0.9, 0.1, 0, 0, 0.5, 0.5, 0.2, 0, 0.8).finished();
  chain.loss = (Vector(3) << 0, 0.5, 1).finished();
  chain.initial = (Vector(3) << 1, 0, 0).finished();
  LossSpec ge = LossSpec::markov(0.2, 0.7, 0.25);
  ge.model = LossModel::kGilbertElliott;
  ge.loss_good = 0.01;
  ge.loss_bad = 0.6;
  for (const LossSpec& loss : {LossSpec::bernoulli(0.25), LossSpec::markov(0.1, 0.6), LossSpec::markov(0.1, 0.6, 0.5), ge, chain}) {
    json doc = With("/network", json::object());
    doc["network"]["sensor"]["loss"] = loss_to_json(loss);
    const LossSpec back = parse_spec(doc).network->sensor.loss;
    EXPECT_EQ(back.model, loss.model);
    EXPECT_EQ(back.p, loss.p);
    EXPECT_EQ(back.q, loss.q);
    EXPECT_EQ(back.pi0, loss.pi0);
    EXPECT_EQ(back.process().transition, loss.process().transition);
    EXPECT_EQ(back.process().loss, loss.process().loss);
    EXPECT_EQ(back.process().initial, loss.process().initial);
  }
}

// ---- defaults ------------------------------------------------------------------------------

TEST(SpecDefaults, MinimalSpec) {
  const Spec spec = parse_spec(Minimal());
  EXPECT_EQ(spec.name, "unnamed");
  EXPECT_EQ(spec.description, "");
  EXPECT_EQ(spec.plant.n(), 2);
  EXPECT_EQ(spec.plant.m(), 1);
  EXPECT_TRUE(Same(spec.plant.W, Matrix::Identity(2, 2)));
  EXPECT_TRUE(Same(spec.plant.P0, Matrix::Identity(2, 2)));
  EXPECT_EQ(spec.gain.source, GainSpec::Source::kLqr);
  EXPECT_TRUE(spec.gain.defaulted);
  EXPECT_TRUE(Same(spec.gain.Q, Matrix::Identity(2, 2)));
  EXPECT_TRUE(Same(spec.gain.R, Matrix::Identity(1, 1)));
  EXPECT_FALSE(spec.loss.has_value());
  EXPECT_FALSE(spec.channel.finite());
  EXPECT_EQ(spec.channel.epsilon, kDefaultStepEpsilon);  // model.hpp's default
  EXPECT_EQ(spec.simulation.steps, 1000);
  EXPECT_EQ(spec.simulation.trajectories, 10000);
  EXPECT_EQ(spec.simulation.seed, 1u);
  EXPECT_EQ(spec.simulation.quantizer, QuantizerKind::kIdeal);
}

TEST(SpecDefaults, LqrWeightDefaultsIndividually) {
  const Spec spec = parse_spec(With("/gain", json::parse(R"({"lqr": {"R": 2}})")));
  EXPECT_FALSE(spec.gain.defaulted);
  EXPECT_TRUE(Same(spec.gain.Q, Matrix::Identity(2, 2)));
  EXPECT_TRUE(Same(spec.gain.R, Matrix::Constant(1, 1, 2.0)));
}

TEST(SpecDefaults, LqrWeightsAreNotCheckedForDefiniteness) {
  // Q PSD and R PD are design/'s checks (spec.hpp): only shapes are validated here.
  const Spec spec =
      parse_spec(With("/gain", json::parse(R"({"lqr": {"Q": [[-1, 0], [0, 1]], "R": 0}})")));
  EXPECT_EQ(spec.gain.Q(0, 0), -1.0);
  EXPECT_EQ(spec.gain.R(0, 0), 0.0);
}

TEST(SpecDefaults, InfiniteCapacitySpellings) {
  EXPECT_FALSE(parse_spec(With("/channel/capacity_bits", "inf")).channel.finite());
  EXPECT_FALSE(parse_spec(With("/channel/capacity_bits", nullptr)).channel.finite());
  EXPECT_EQ(parse_spec(With("/channel/capacity_bits", 0)).channel.capacity_bits, 0.0);
}

TEST(SpecDefaults, IntegersWrittenAsDoubles) {
  // 1e3 is a double in JSON text; a whole number is accepted as a count.
  EXPECT_EQ(parse_spec(With("/simulation", json::parse(R"({"steps": 1e3})"))).simulation.steps,
            1000);
  // The largest uint64 is a valid seed.
  const auto seed =
      parse_spec(With("/simulation", json::parse(R"({"seed": 18446744073709551615})")))
          .simulation.seed;
  EXPECT_EQ(seed, std::numeric_limits<std::uint64_t>::max());
}

TEST(SpecDefaults, MarkovFrozenChainWithStart) {
  const Spec spec =
      parse_spec(With("/loss", json::parse(R"({"model": "markov", "p": 0, "q": 0, "pi0": 1})")));
  EXPECT_EQ(spec.loss->initial_loss_probability(), 1.0);
}

// ---- the example files --------------------------------------------------------------------

TEST(SpecExamples, AllSixParse) {
  for (const auto* name :
       {"paper-bernoulli-scalar-trajectory", "paper-bernoulli-scalar", "paper-markov-scalar-bursty",
        "paper-markov-scalar", "pendulum-2x2", "two-input-3x3-markov"}) {
    SCOPED_TRACE(name);
    const SpecFile file = load_spec_file(Example(name));
    EXPECT_EQ(file.spec.name, name);  // every example names itself after its file
    EXPECT_EQ(file.path, Example(name));
    EXPECT_EQ(file.hash.rfind("fnv1a64:", 0), 0u);
  }
}

TEST(SpecExamples, PaperBernoulliScalar) {
  // Values as written in examples/paper-bernoulli-scalar.json (the paper's Bernoulli example).
  const Spec spec = load_spec_file(Example("paper-bernoulli-scalar")).spec;
  EXPECT_TRUE(spec.plant.scalar());
  EXPECT_TRUE(Same(spec.plant.A, Matrix::Constant(1, 1, 3.3)));
  EXPECT_TRUE(Same(spec.plant.P0, Matrix::Constant(1, 1, 4.0)));
  EXPECT_EQ(spec.gain.source, GainSpec::Source::kGiven);
  EXPECT_TRUE(Same(spec.gain.L, Matrix::Constant(1, 1, 2.9)));
  ASSERT_TRUE(spec.loss.has_value());
  EXPECT_EQ(spec.loss->p, 0.05);
  EXPECT_TRUE(spec.channel.finite());
  EXPECT_EQ(spec.channel.capacity_bits, 6.0);
  EXPECT_EQ(spec.channel.epsilon, kDefaultStepEpsilon);
  EXPECT_EQ(spec.simulation.trajectories, 10000);
}

TEST(SpecExamples, Pendulum) {
  // examples/pendulum-2x2.json: LQR with Q = I, R = 1 written out, Bernoulli p = 0.1.
  const Spec spec = load_spec_file(Example("pendulum-2x2")).spec;
  EXPECT_EQ(spec.plant.n(), 2);
  EXPECT_EQ(spec.plant.m(), 1);
  EXPECT_EQ(spec.gain.source, GainSpec::Source::kLqr);
  EXPECT_FALSE(spec.gain.defaulted);
  EXPECT_TRUE(Same(spec.gain.Q, Matrix::Identity(2, 2)));
  EXPECT_TRUE(Same(spec.gain.R, Matrix::Identity(1, 1)));
  EXPECT_EQ(spec.loss->p, 0.1);
  EXPECT_EQ(spec.channel.capacity_bits, 8.0);
}

TEST(SpecExamples, TwoInputMarkov) {
  // examples/two-input-3x3-markov.json: no gain (default LQR Q = I3, R = I2), no P0, no pi0.
  const Spec spec = load_spec_file(Example("two-input-3x3-markov")).spec;
  EXPECT_EQ(spec.plant.n(), 3);
  EXPECT_EQ(spec.plant.m(), 2);
  EXPECT_TRUE(spec.gain.defaulted);
  EXPECT_TRUE(Same(spec.gain.Q, Matrix::Identity(3, 3)));
  EXPECT_TRUE(Same(spec.gain.R, Matrix::Identity(2, 2)));
  EXPECT_TRUE(Same(spec.plant.W, Matrix::Identity(3, 3)));
  EXPECT_TRUE(Same(spec.plant.P0, Matrix::Identity(3, 3)));
  const LossSpec& markov = *spec.loss;
  EXPECT_EQ(markov.model, LossModel::kMarkov);
  EXPECT_EQ(markov.p, 0.1);
  EXPECT_EQ(markov.q, 0.6);
  EXPECT_FALSE(markov.pi0.has_value());
  EXPECT_NEAR(markov.initial_loss_probability(), 0.1 / 0.7, kFewRoundings);  // stationary p / (p + q)
  EXPECT_FALSE(spec.channel.finite());
}

TEST(SpecExamples, PaperMarkovStartsOn) {
  // examples/paper-markov-scalar.json: pi0 = 0 given, so the switch starts ON.
  const Spec spec = load_spec_file(Example("paper-markov-scalar")).spec;
  const LossSpec& markov = *spec.loss;
  EXPECT_EQ(markov.model, LossModel::kMarkov);
  EXPECT_EQ(markov.q, 0.95);
  EXPECT_EQ(markov.initial_loss_probability(), 0.0);
}

// ---- files and hashes ----------------------------------------------------------------------

TEST(SpecHash, Fnv1a64ReferenceValues) {
  // FNV-1a test vectors (Fowler/Noll/Vo reference): "" is the offset basis itself.
  EXPECT_EQ(content_hash(""), "fnv1a64:cbf29ce484222325");
  EXPECT_EQ(content_hash("a"), "fnv1a64:af63dc4c8601ec8c");
  EXPECT_EQ(content_hash("foobar"), "fnv1a64:85944171f73967e8");
}

TEST(SpecFileLoad, HashesTheBytes) {
  const std::string text = Minimal().dump();
  const TempFile file("hash", text);
  const SpecFile loaded = load_spec_file(file.path());
  EXPECT_EQ(loaded.hash, content_hash(text));
  EXPECT_EQ(loaded.path, file.path());
}

TEST(SpecFileLoad, NameDefaultsToFileStem) {
  const TempFile file("stem", Minimal().dump());
  EXPECT_EQ(load_spec_file(file.path()).spec.name,
            std::filesystem::path(file.path()).stem().string());
}

TEST(SpecFileLoad, MissingFile) {
  EXPECT_TRUE(FileRejected("/nonexistent/x.json", "spec",
                           "cannot read '/nonexistent/x.json': No such file or directory"));
}

TEST(SpecFileLoad, DirectoryIsNotAFile) {
  EXPECT_TRUE(
      FileRejected(std::filesystem::temp_directory_path().string(), "spec", "Is a directory"));
}

TEST(SpecFileLoad, TruncatedJson) {
  // Line 3 is `    "A": [[1` (12 characters); the parser fails on the end of input, which
  // nlohmann-json counts as character 13 of that line.
  const TempFile file("truncated", "{\n  \"plant\": {\n    \"A\": [[1");
  EXPECT_TRUE(FileRejected(file.path(), "spec", "malformed JSON at line 3, column 13: "));
  EXPECT_TRUE(FileRejected(file.path(), "spec", "unexpected end of input"));
}

TEST(SpecFileLoad, MalformedJson) {
  // Line 2 is `  "plant": tru` (14 characters); the parser fails on the newline that follows
  // the invalid literal, reported as column 15 of line 2.
  const TempFile file("malformed", "{\n  \"plant\": tru\n}");
  EXPECT_TRUE(FileRejected(file.path(), "spec", "malformed JSON at line 2, column 15: "));
  EXPECT_TRUE(FileRejected(file.path(), "spec", "invalid literal"));
}

TEST(SpecFileLoad, NumberOverflow) {
  // 1e400 exceeds double range; nlohmann-json refuses it rather than reading inf. The
  // position is that of the number's last digit: line 2, column 14 of `  "x": [[1e400]]`.
  const TempFile file("overflow", "{\n  \"x\": [[1e400]]\n}");
  EXPECT_TRUE(
      FileRejected(file.path(), "spec", "line 2, column 14: number overflow parsing '1e400'"));
}

TEST(SpecFileLoad, InvalidContent) {
  const TempFile file("content",
                      With("/loss", json::parse(R"({"model": "bernoulli", "p": 2})")).dump());
  EXPECT_TRUE(FileRejected(file.path(), "loss.p", "must be in [0, 1], got 2"));
}

// ---- top level ------------------------------------------------------------------------------

TEST(SpecTopLevel, MustBeObject) {
  EXPECT_TRUE(Rejects(json::parse("[1, 2]"), "spec", "expected a JSON object at the top level"));
}

TEST(SpecTopLevel, UnknownKey) {
  EXPECT_TRUE(Rejects(With("/simulaton", json::object()), "simulaton",
                      "unknown key (allowed: name, description, plant, gain, loss, network, estimator, cost, channel, "
                      "simulation)"));
}

TEST(SpecTopLevel, NameMustBeString) {
  EXPECT_TRUE(Rejects(With("/name", 3), "name", "expected a string, got number 3"));
}

TEST(SpecTopLevel, DescriptionMustBeString) {
  EXPECT_TRUE(Rejects(With("/description", json::array()), "description", "expected a string"));
}

// ---- plant ----------------------------------------------------------------------------------

TEST(SpecPlant, Required) { EXPECT_TRUE(Rejects(json::object(), "plant", "required")); }

TEST(SpecPlant, MustBeObject) {
  EXPECT_TRUE(Rejects(With("/plant", 3.3), "plant", "expected an object, got number 3.3"));
}

TEST(SpecPlant, UnknownKey) {
  EXPECT_TRUE(Rejects(With("/plant/foo", 1), "plant.foo", "unknown key (allowed: A, B, W, P0, dt, Ts, C, D, V, continuous)"));
}

TEST(SpecPlant, ARequired) {
  json document = Minimal();
  document["plant"].erase("A");
  EXPECT_TRUE(Rejects(document, "plant.A", "required"));
}

TEST(SpecPlant, BRequired) {
  json document = Minimal();
  document["plant"].erase("B");
  EXPECT_TRUE(Rejects(document, "plant.B", "required"));
}

TEST(SpecPlant, AMustBeSquare) {
  EXPECT_TRUE(Rejects(With("/plant/A", json::parse("[[1, 2, 3], [4, 5, 6]]")), "plant.A",
                      "must be square, got 2x3"));
}

TEST(SpecPlant, AMustBeNonEmpty) {
  EXPECT_TRUE(Rejects(With("/plant/A", json::array()), "plant.A", "non-empty"));
}

TEST(SpecPlant, AWrongType) {
  EXPECT_TRUE(Rejects(With("/plant/A", "eye(2)"), "plant.A",
                      "expected a number or an array of rows, got string \"eye(2)\""));
}

TEST(SpecPlant, AFlatArray) {
  EXPECT_TRUE(Rejects(With("/plant/A", json::parse("[1, 2]")), "plant.A",
                      "expected an array of rows (e.g. [[1, 2]])"));
}

TEST(SpecPlant, ARaggedRows) {
  EXPECT_TRUE(Rejects(With("/plant/A", json::parse("[[1, 2], [3, 4, 5]]")), "plant.A[1]",
                      "expected 2 entries like row 0, got 3"));
}

TEST(SpecPlant, ANonNumericEntry) {
  EXPECT_TRUE(Rejects(With("/plant/A", json::parse(R"([[1, "x"], [0, 1]])")), "plant.A[0][1]",
                      "expected a number, got string \"x\""));
}

TEST(SpecPlant, ATooDeep) {
  EXPECT_TRUE(Rejects(With("/plant/A", json::parse("[[[1]], [[2]]]")), "plant.A[0][0]",
                      "nested too deeply"));
}

TEST(SpecPlant, ANonFinite) {
  EXPECT_TRUE(Rejects(With("/plant/A/1/1", kInf), "plant.A[1][1]", "must be finite, got inf"));
  EXPECT_TRUE(Rejects(With("/plant/B/0/0", std::numeric_limits<double>::quiet_NaN()),
                      "plant.B[0][0]", "must be finite, got nan"));
}

TEST(SpecPlant, BRowsMustMatchA) {
  try {
    parse_spec(With("/plant/B", json::parse("[[0], [1], [2]]")));
    ADD_FAILURE() << "no InputError";
  } catch (const InputError& error) {
    EXPECT_EQ(std::string(error.what()), "plant.B: expected 2 rows to match A (2x2), got 3");
  }
}

TEST(SpecPlant, CovarianceShape) {
  EXPECT_TRUE(Rejects(With("/plant/W", json::parse("[[1, 0, 0], [0, 1, 0], [0, 0, 1]]")), "plant.W",
                      "expected 2x2 (n x n, to match A), got 3x3"));
}

TEST(SpecPlant, CovarianceMustBePsd) {
  // diag(1, -0.5): the eigensolve of a diagonal matrix returns its diagonal exactly.
  try {
    parse_spec(With("/plant/W", json::parse("[[1, 0], [0, -0.5]]")));
    ADD_FAILURE() << "no InputError";
  } catch (const InputError& error) {
    EXPECT_EQ(std::string(error.what()),
              "plant.W: must be symmetric positive semidefinite (smallest eigenvalue -0.5)");
  }
}

TEST(SpecPlant, CovarianceMustBeSymmetric) {
  EXPECT_TRUE(Rejects(With("/plant/W", json::parse("[[1, 0.3], [0, 1]]")), "plant.W",
                      "not symmetric: max |W - W^T| = 0.3"));
}

TEST(SpecPlant, InitialCovarianceMustBePsd) {
  // [[1, 2], [2, 1]] has eigenvalues 1 -+ 2 = {-1, 3}; the message rounds to 6 digits, so
  // the eigensolver's round-off (-0.9999999999999998) does not show.
  EXPECT_TRUE(Rejects(With("/plant/P0", json::parse("[[1, 2], [2, 1]]")), "plant.P0",
                      "must be symmetric positive semidefinite (smallest eigenvalue -1)"));
}

// ---- gain -----------------------------------------------------------------------------------

TEST(SpecGain, MustBeObject) {
  EXPECT_TRUE(Rejects(With("/gain", "lqr"), "gain", "expected an object, got string \"lqr\""));
}

TEST(SpecGain, UnknownKey) {
  EXPECT_TRUE(Rejects(With("/gain", json::parse(R"({"G": [[1, 1]]})")), "gain.G",
                      "unknown key (allowed: L, lqr)"));
  // MATLAB users write K: the message says what covop calls it.
  EXPECT_TRUE(Rejects(With("/gain", json::parse(R"({"K": [[1, 1]]})")), "gain.K", "covop calls the gain L, u = -L x"));
}

// What MATLAB's jsonencode writes for a 4-state single-input plant: B and L as flat arrays
// (their shapes are implied: B has n rows, L has n columns), and a C row.
TEST(SpecMatlab, FlatVectorsWhereTheShapeIsImplied) {
  const Spec spec = parse_spec(json::parse(R"({
    "plant": {"A": [[1, 0.1, 0, 0], [0, 1, 0, 0], [0, 0, 0.9, 0.1], [0, 0, 0, 0.8]],
              "B": [0, 0.1, 0, 1], "C": [1, 0, 0, 0], "D": 0, "Ts": 0.01},
    "gain": {"L": [0.5, 0.9, 0.1, 0.2]}})"));
  EXPECT_EQ(spec.plant.B.rows(), 4);
  EXPECT_EQ(spec.plant.B.cols(), 1);
  EXPECT_EQ(spec.plant.B(3, 0), 1.0);
  EXPECT_EQ(spec.gain.L.rows(), 1);
  EXPECT_EQ(spec.gain.L.cols(), 4);
  EXPECT_EQ(spec.gain.L(0, 1), 0.9);
  EXPECT_EQ(spec.plant.C.rows(), 1);
  EXPECT_EQ(spec.plant.dt, 0.01);
  EXPECT_TRUE(Rejects(With("/plant/B", json::parse("[1, 2, 3]")), "plant.B", "must have 2 numbers"));
  json both = With("/plant/Ts", 0.1);
  both["plant"]["dt"] = 0.1;
  EXPECT_TRUE(Rejects(both, "plant.dt", "give the sample time once"));
}

// JSON comments (// and /* */), as in the README's own spec example.
TEST(SpecMatlab, CommentsAreAccepted) {
  const Spec spec = parse_spec_text(R"({ /* a pendulum */
    "plant": { "A": [[1.2, 1], [0, 1.1]], "B": [[0], [1]] },  // W, P0 default to I
    "loss": { "model": "bernoulli", "p": 0.1 } })");
  EXPECT_EQ(spec.plant.n(), 2);
}

// The README's commented example (the jsonc block after the spec-example marker) parses.
TEST(SpecMatlab, TheReadmeExampleParses) {
  std::ifstream file(COVOP_EXAMPLES_DIR "/../README.md");
  ASSERT_TRUE(file) << "README.md not found";
  const std::string text((std::istreambuf_iterator<char>(file)), std::istreambuf_iterator<char>());
  const std::size_t marker = text.find("<!-- spec-example -->");
  ASSERT_NE(marker, std::string::npos);
  const std::size_t open = text.find("```jsonc\n", marker), close = text.find("```", open + 8);
  ASSERT_NE(open, std::string::npos);
  ASSERT_NE(close, std::string::npos);
  const Spec spec = parse_spec_text(text.substr(open + 9, close - open - 9));
  EXPECT_EQ(spec.name, "pendulum-with-comments");
  EXPECT_EQ(spec.plant.B.rows(), 2);
  EXPECT_EQ(spec.plant.dt, 0.01);
  ASSERT_TRUE(spec.loss.has_value());
  EXPECT_EQ(spec.loss->model, LossModel::kMarkov);
}

// Zero-order hold of the continuous double integrator x'' = u + w at Ts = 0.1 with
// W_c = diag(0, q): A = [[1, Ts], [0, 1]], B = [Ts^2/2, Ts], and Van Loan's
// W = q [[Ts^3/3, Ts^2/2], [Ts^2/2, Ts]] (closed forms of the integrals).
TEST(SpecContinuous, DoubleIntegratorZeroOrderHold) {
  const double q = 2.0, Ts = 0.1;
  const Spec spec = parse_spec(json::parse(R"({
    "plant": {"A": [[0, 1], [0, 0]], "B": [[0], [1]], "W": [[0, 0], [0, 2]], "Ts": 0.1, "continuous": true}})"));
  const Matrix A = (Matrix(2, 2) << 1, Ts, 0, 1).finished();
  const Matrix B = (Matrix(2, 1) << Ts * Ts / 2, Ts).finished();
  const Matrix W = q * (Matrix(2, 2) << Ts * Ts * Ts / 3, Ts * Ts / 2, Ts * Ts / 2, Ts).finished();
  EXPECT_LE((spec.plant.A - A).norm(), kDiscretizedClosedForm);
  EXPECT_LE((spec.plant.B - B).norm(), kDiscretizedClosedForm);
  EXPECT_LE((spec.plant.W - W).norm(), kDiscretizedClosedForm);
  EXPECT_TRUE(spec.plant.continuous());
  EXPECT_EQ(spec.plant.A_continuous(0, 1), 1.0);
  EXPECT_TRUE(Rejects(With("/plant/continuous", true), "plant.continuous", "needs plant.Ts"));
}

TEST(SpecGain, BothSources) {
  EXPECT_TRUE(Rejects(With("/gain", json::parse(R"({"L": [[1, 1]], "lqr": {}})")), "gain",
                      "exactly one of L or lqr, got both"));
}

TEST(SpecGain, NeitherSource) {
  EXPECT_TRUE(
      Rejects(With("/gain", json::object()), "gain", "exactly one of L or lqr, got neither"));
}

TEST(SpecGain, GivenGainShape) {
  try {
    parse_spec(With("/gain/L", json::parse("[[1, 0], [0, 1]]")));
    ADD_FAILURE() << "no InputError";
  } catch (const InputError& error) {
    EXPECT_EQ(std::string(error.what()), "gain.L: expected 1x2 (m x n), got 2x2");
  }
}

TEST(SpecGain, GivenGainParsed) {
  const Spec spec = parse_spec(With("/gain/L", json::parse("[[0.5, 2]]")));
  EXPECT_EQ(spec.gain.source, GainSpec::Source::kGiven);
  Matrix L(1, 2);
  L << 0.5, 2;
  EXPECT_TRUE(Same(spec.gain.L, L));
}

TEST(SpecGain, LqrMustBeObject) {
  EXPECT_TRUE(Rejects(With("/gain/lqr", true), "gain.lqr", "expected an object, got boolean true"));
}

TEST(SpecGain, LqrUnknownKey) {
  EXPECT_TRUE(Rejects(With("/gain/lqr/S", 1), "gain.lqr.S", "unknown key (allowed: Q, R)"));
}

TEST(SpecGain, LqrQShape) {
  EXPECT_TRUE(Rejects(With("/gain/lqr/Q", 1), "gain.lqr.Q", "expected 2x2 (n x n), got 1x1"));
}

TEST(SpecGain, LqrRShape) {
  EXPECT_TRUE(Rejects(With("/gain/lqr/R", json::parse("[[1, 0], [0, 1]]")), "gain.lqr.R",
                      "expected 1x1 (m x m), got 2x2"));
}

TEST(SpecGain, LqrWeightsMustBeFinite) {
  EXPECT_TRUE(Rejects(With("/gain/lqr/R", kInf), "gain.lqr.R", "must be finite"));
}

// ---- loss -----------------------------------------------------------------------------------

TEST(SpecLoss, MustBeObject) {
  EXPECT_TRUE(Rejects(With("/loss", 0.1), "loss", "expected an object, got number 0.1"));
}

TEST(SpecLoss, UnknownKey) {
  EXPECT_TRUE(Rejects(With("/loss", json::parse(R"({"model": "bernoulli", "P": 0.1})")), "loss.P",
                      "unknown key (allowed: model, p, q, pi0)"));
}

TEST(SpecLoss, ModelRequired) {
  EXPECT_TRUE(Rejects(With("/loss", json::parse(R"({"p": 0.1})")), "loss.model", "required"));
}

TEST(SpecLoss, ModelMustBeString) {
  EXPECT_TRUE(Rejects(With("/loss", json::parse(R"({"model": 1, "p": 0.1})")), "loss.model",
                      "expected a string, got number 1"));
}

TEST(SpecLoss, UnknownModel) {
  EXPECT_TRUE(Rejects(With("/loss", json::parse(R"({"model": "gilbert", "p": 0.1})")), "loss.model",
                      "unknown model 'gilbert' (allowed: bernoulli, markov)"));
}

TEST(SpecLoss, BernoulliNeedsP) {
  EXPECT_TRUE(Rejects(With("/loss", json::parse(R"({"model": "bernoulli"})")), "loss.p",
                      "required for model bernoulli"));
}

TEST(SpecLoss, BernoulliRejectsMarkovKeys) {
  EXPECT_TRUE(Rejects(With("/loss", json::parse(R"({"model": "bernoulli", "p": 0.1, "q": 0.5})")),
                      "loss.q", "not used by model bernoulli"));
}

TEST(SpecLoss, ProbabilityAboveOne) {
  try {
    parse_spec(With("/loss", json::parse(R"({"model": "bernoulli", "p": 1.5})")));
    ADD_FAILURE() << "no InputError";
  } catch (const InputError& error) {
    EXPECT_EQ(std::string(error.what()), "loss.p: must be in [0, 1], got 1.5");
  }
}

TEST(SpecLoss, ProbabilityNegative) {
  EXPECT_TRUE(Rejects(With("/loss", json::parse(R"({"model": "bernoulli", "p": -0.1})")), "loss.p",
                      "must be in [0, 1], got -0.1"));
}

TEST(SpecLoss, ProbabilityWrongType) {
  EXPECT_TRUE(Rejects(With("/loss", json::parse(R"({"model": "bernoulli", "p": "5%"})")), "loss.p",
                      "expected a number, got string \"5%\""));
}

TEST(SpecLoss, ProbabilityNonFinite) {
  EXPECT_TRUE(Rejects(With("/loss", json{{"model", "bernoulli"}, {"p", kInf}}), "loss.p",
                      "must be finite"));
}

TEST(SpecLoss, MarkovNeedsQ) {
  EXPECT_TRUE(Rejects(With("/loss", json::parse(R"({"model": "markov", "p": 0.1})")), "loss.q",
                      "required for model markov"));
}

TEST(SpecLoss, MarkovQOutOfRange) {
  EXPECT_TRUE(Rejects(With("/loss", json::parse(R"({"model": "markov", "p": 0.1, "q": 2})")),
                      "loss.q", "must be in [0, 1], got 2"));
}

TEST(SpecLoss, MarkovPi0OutOfRange) {
  EXPECT_TRUE(
      Rejects(With("/loss", json::parse(R"({"model": "markov", "p": 0.1, "q": 0.5, "pi0": -1})")),
              "loss.pi0", "must be in [0, 1], got -1"));
}

TEST(SpecLoss, MarkovFrozenChainNeedsPi0) {
  EXPECT_TRUE(Rejects(With("/loss", json::parse(R"({"model": "markov", "p": 0, "q": 0})")), "loss",
                      "no stationary distribution"));
}

// ---- channel ------------------------------------------------------------------------------

TEST(SpecChannel, MustBeObject) {
  EXPECT_TRUE(Rejects(With("/channel", 6), "channel", "expected an object, got number 6"));
}

TEST(SpecChannel, UnknownKey) {
  EXPECT_TRUE(Rejects(With("/channel/capacity", 6), "channel.capacity",
                      "unknown key (allowed: capacity_bits, epsilon)"));
}

TEST(SpecChannel, NegativeCapacity) {
  EXPECT_TRUE(
      Rejects(With("/channel/capacity_bits", -1), "channel.capacity_bits", "must be >= 0, got -1"));
}

TEST(SpecChannel, CapacityWrongType) {
  EXPECT_TRUE(Rejects(With("/channel/capacity_bits", "lots"), "channel.capacity_bits",
                      "expected a number, \"inf\" or null, got string \"lots\""));
}

TEST(SpecChannel, CapacityNonFiniteNumber) {
  // Infinite capacity is spelled "inf" or null; an inf double in a built document is refused
  // like any other non-finite number.
  EXPECT_TRUE(
      Rejects(With("/channel/capacity_bits", kInf), "channel.capacity_bits", "must be finite"));
}

TEST(SpecChannel, EpsilonMustBePositive) {
  EXPECT_TRUE(Rejects(With("/channel/epsilon", 0), "channel.epsilon", "must be > 0, got 0"));
  const json negative = With("/channel/epsilon", -1e-6);
  EXPECT_TRUE(Rejects(negative, "channel.epsilon", "must be > 0, got -1e-06"));
}

TEST(SpecChannel, EpsilonWrongType) {
  EXPECT_TRUE(Rejects(With("/channel/epsilon", "small"), "channel.epsilon",
                      "expected a number, got string \"small\""));
}

// ---- simulation ---------------------------------------------------------------------------

TEST(SpecSimulation, MustBeObject) {
  EXPECT_TRUE(Rejects(With("/simulation", json::array()), "simulation",
                      "expected an object, got an empty array"));
}

TEST(SpecSimulation, UnknownKey) {
  EXPECT_TRUE(Rejects(With("/simulation/step", 10), "simulation.step",
                      "unknown key (allowed: steps, trajectories, seed, quantizer)"));
}

TEST(SpecSimulation, StepsAtLeastOne) {
  EXPECT_TRUE(
      Rejects(With("/simulation/steps", 0), "simulation.steps", "must be an integer >= 1, got 0"));
}

TEST(SpecSimulation, StepsMustBeWhole) {
  EXPECT_TRUE(Rejects(With("/simulation/steps", 2.5), "simulation.steps",
                      "must be an integer >= 1, got 2.5"));
}

TEST(SpecSimulation, StepsWrongType) {
  EXPECT_TRUE(
      Rejects(With("/simulation/steps", "1000"), "simulation.steps", "got string \"1000\""));
}

TEST(SpecSimulation, TrajectoriesNotNegative) {
  EXPECT_TRUE(Rejects(With("/simulation/trajectories", -3), "simulation.trajectories",
                      "must be an integer >= 1, got -3"));
}

TEST(SpecSimulation, SeedNotNegative) {
  EXPECT_TRUE(
      Rejects(With("/simulation/seed", -1), "simulation.seed", "must be an integer >= 0, got -1"));
}

TEST(SpecSimulation, SeedMustBeWhole) {
  EXPECT_TRUE(Rejects(With("/simulation/seed", 0.5), "simulation.seed",
                      "must be an integer >= 0, got 0.5"));
}

TEST(SpecSimulation, SeedAboveUint64) {
  // 2^64 is the first double past the uint64 range.
  EXPECT_TRUE(Rejects(With("/simulation/seed", 18446744073709551616.0), "simulation.seed",
                      "must be an integer >= 0"));
}

TEST(SpecSimulation, UnknownQuantizer) {
  EXPECT_TRUE(Rejects(With("/simulation/quantizer", "perfect"), "simulation.quantizer",
                      "unknown quantizer 'perfect' (allowed: ideal, finite, zoom)"));
}

TEST(SpecSimulation, QuantizerMustBeString) {
  EXPECT_TRUE(Rejects(With("/simulation/quantizer", 1), "simulation.quantizer",
                      "expected a string, got number 1"));
}

TEST(SpecSimulation, Parsed) {
  const Spec spec = parse_spec(
      With("/simulation",
           json::parse(R"({"steps": 50, "trajectories": 3, "seed": 0, "quantizer": "zoom"})")));
  EXPECT_EQ(spec.simulation.steps, 50);
  EXPECT_EQ(spec.simulation.trajectories, 3);
  EXPECT_EQ(spec.simulation.seed, 0u);
  EXPECT_EQ(spec.simulation.quantizer, QuantizerKind::kZoom);
}


// ---- hostile and extreme input ------------------------------------------------------------

/// parse_spec_text's InputError, or a failure when the text is accepted.
::testing::AssertionResult RejectsText(const std::string& text, const std::string& field,
                                     const std::string& part) {
  try {
    parse_spec_text(text);
  } catch (const InputError& error) {
    return HasError(error, field, part);
  }
  return ::testing::AssertionFailure() << "no InputError for " << text.substr(0, 200);
}

/// Every error message must serialise as JSON (with --json it is written as an object).
bool SerialisesAsJson(const InputError& error) {
  try {
    (void)json{{"field", error.field()}, {"message", error.rule()}}.dump();
    return true;
  } catch (const json::exception&) {
    return false;
  }
}

TEST(SpecHostile, UnknownKeyNamesTheClosestKey) {
  // "simulaton" is one deletion from "simulation"; "modle" a transposition of "model".
  EXPECT_TRUE(Rejects(With("/simulaton", json::object()), "simulaton", "did you mean 'simulation'?"));
  EXPECT_TRUE(Rejects(With("/loss", json::parse(R"({"modle": "bernoulli", "p": 0.1})")), "loss.modle",
                      "did you mean 'model'?"));
  // Nothing within a third of the word's length: no guess.
  try {
    parse_spec(With("/plant/foo", 1));
    ADD_FAILURE() << "accepted plant.foo";
  } catch (const InputError& error) {
    EXPECT_EQ(std::string(error.rule()).find("did you mean"), std::string::npos) << error.what();
  }
}

TEST(SpecHostile, InvalidUtf8IsEscapedInTheMessage) {
  // A raw 0xFF byte inside the name, and UTF-16 text: nlohmann's message quotes the bytes.
  const std::string bad_name = std::string(R"({"name": "a)") + '\xff' + R"(", "plant": {"A": 1, "B": 1}})";
  std::string utf16;
  for (const char c : std::string(R"({"plant": {"A": 1, "B": 1}})")) {
    utf16 += c;
    utf16 += '\0';
  }
  for (const std::string& text : {bad_name, std::string("\xff\xfe") + utf16, utf16,
                                  std::string(R"({"plant")") + '\xff' + R"(: 1})"}) {
    try {
      parse_spec_text(text);
      ADD_FAILURE() << "accepted invalid UTF-8";
    } catch (const InputError& error) {
      EXPECT_EQ(error.field(), "spec");
      EXPECT_TRUE(SerialisesAsJson(error)) << error.what();
    }
  }
  try {
    parse_spec_text(bad_name);
  } catch (const InputError& error) {
    EXPECT_NE(std::string(error.rule()).find("\\xFF"), std::string::npos) << error.what();
  }
}

TEST(SpecHostile, DuplicateKeysAreRefusedByPath) {
  EXPECT_TRUE(RejectsText(R"({"plant": {"A": 1, "B": 1, "A": 2}})", "plant.A", "duplicate key"));
  EXPECT_TRUE(RejectsText(R"({"name": "a", "name": "b", "plant": {"A": 1, "B": 1}})", "name",
                          "duplicate key"));
  // Equal keys in different objects are fine.
  EXPECT_NO_THROW(parse_spec_text(
      R"({"plant": {"A": 1, "B": 1}, "loss": {"model": "markov", "p": 0.1, "q": 0.5}})"));
}

TEST(SpecHostile, LongStringsAndDocumentsAreRefused) {
  // A 5 MB name: refused by the document limit (8 MiB) only if larger; here by the string limit.
  const std::string huge(5'000'000, 'x');
  EXPECT_TRUE(RejectsText(R"({"name": ")" + huge + R"(", "plant": {"A": 1, "B": 1}})", "name",
                          "longer than the limit of 4096"));
  // A name within the string limit but over the name limit (256 bytes).
  EXPECT_TRUE(Rejects(With("/name", std::string(300, 'n')), "name", "at most 256 bytes"));
  EXPECT_TRUE(RejectsText(std::string(kMaxDocumentBytes + 1, ' '), "spec", "larger than the limit"));
  // 100 nested arrays: deeper than the 64 levels allowed.
  EXPECT_TRUE(RejectsText(R"({"plant": {"A": )" + std::string(100, '[') + std::string(100, ']') + "}}",
                          "spec", "nested deeper than 64"));
}

TEST(SpecHostile, DevZeroStopsAtTheLimit) {
  // /dev/zero never ends: the reader stops one buffer past 8 MiB instead of filling memory.
  try {
    load_spec_file("/dev/zero");
    ADD_FAILURE() << "accepted /dev/zero";
  } catch (const InputError& error) {
    EXPECT_TRUE(HasError(error, "spec", "larger than the limit of 8 MiB"));
  }
}

TEST(SpecHostile, NameIsOneLineOfText) {
  // The gnuplot injection reproducer: a newline would start a new script line.
  EXPECT_TRUE(Rejects(With("/name", "x\n!touch INJECTED\n#"), "name",
                      "one line of printable text (control character U+000A at byte 1)"));
  EXPECT_TRUE(Rejects(With("/name", "\x1b[31m"), "name", "U+001B"));
  EXPECT_NO_THROW(parse_spec(With("/name", "`touch x` $(touch y) </script> !z 'q'")));
}

TEST(SpecHostile, OverflowingProductsAreRefusedNamingTheField) {
  // A = 2 with L = 1e200: A - BL = -1e200, whose square overflows a double.
  EXPECT_TRUE(Rejects(json::parse(R"({"plant": {"A": 2, "B": 1}, "gain": {"L": 1e200}})"), "gain.L",
                      "||B L||_F = 1e+200 exceeds the limit 1e+38"));
  // A 5-state Jordan block scaled by 1e154 (squares of its entries overflow).
  json jordan = json::array();
  for (int i = 0; i < 5; ++i) {
    json row = json::array();
    for (int j = 0; j < 5; ++j) row.push_back(i == j ? 1.1e154 : (j == i + 1 ? 1e154 : 0.0));
    jordan.push_back(row);
  }
  json document = Minimal();
  document["plant"] = {{"A", jordan}, {"B", json::array({{1}, {1}, {1}, {1}, {1}})}};
  EXPECT_TRUE(Rejects(document, "plant.A", "||A||_F"));
  EXPECT_TRUE(Rejects(With("/plant/W", json::parse("[[1e200, 0], [0, 1]]")), "plant.W", "||W||_F"));
  // At the limits' scale of sensible plants nothing is refused.
  EXPECT_NO_THROW(parse_spec(json::parse(R"({"plant": {"A": 1e20, "B": 1}, "gain": {"L": 1e20}})")));
}

TEST(SpecHostile, IntegralDoublesAndHugeCountsAreOneRule) {
  // 1e3 is an integer written as a double: accepted as a seed, as in batches.
  EXPECT_EQ(parse_spec(With("/simulation", json::parse(R"({"seed": 1e3})"))).simulation.seed, 1000u);
  // 2^64 - 1 is reported as itself (never as -1).
  EXPECT_TRUE(Rejects(With("/simulation", json::parse(R"({"trajectories": 18446744073709551615})")),
                      "simulation.trajectories", "got 18446744073709551615"));
}

}  // namespace
}  // namespace covop
