// Tests of core/json_io: matrix reading (with its errors, one test per documented throw)
// and the writers' refusal of non-finite values.
#include <gtest/gtest.h>

#include <limits>
#include <optional>
#include <stdexcept>
#include <string>

#include "covop/core/errors.hpp"
#include "covop/core/json_io.hpp"

namespace covop {
namespace {

using nlohmann::json;

constexpr double kInf = std::numeric_limits<double>::infinity();
constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();

/// Runs matrix_from_json and checks it throws InputError with `field` and a rule that
/// contains `part`.
testing::AssertionResult MatrixReadFails(const json& value, const std::string& field,
                                         const std::string& part) {
  try {
    matrix_from_json(value, "plant.A");
  } catch (const InputError& error) {
    if (error.field() != field) return testing::AssertionFailure() << "field of " << error.what();
    if (error.rule().find(part) == std::string::npos) {
      return testing::AssertionFailure() << "rule of " << error.what() << " lacks '" << part << "'";
    }
    return testing::AssertionSuccess();
  }
  return testing::AssertionFailure() << "no InputError for " << value.dump();
}

TEST(JsonIoRead, NumberIsOneByOne) {
  const Matrix M = matrix_from_json(json(3.3), "plant.A");
  ASSERT_EQ(M.rows(), 1);
  ASSERT_EQ(M.cols(), 1);
  EXPECT_EQ(M(0, 0), 3.3);
  EXPECT_EQ(matrix_from_json(json(2), "x")(0, 0), 2.0);  // integers convert exactly
}

TEST(JsonIoRead, ArrayOfRows) {
  const Matrix M = matrix_from_json(json::parse("[[1, 2, 3], [4, 5, 6.5]]"), "plant.B");
  Matrix expected(2, 3);
  expected << 1, 2, 3, 4, 5, 6.5;
  EXPECT_EQ(M, expected);
  EXPECT_EQ(matrix_from_json(json::parse("[[7]]"), "x"), Matrix::Constant(1, 1, 7.0));
}

TEST(JsonIoRead, RejectsWrongType) {
  EXPECT_TRUE(MatrixReadFails(json("1, 2"), "plant.A",
                              "expected a number or an array of rows, got string \"1, 2\""));
  EXPECT_TRUE(MatrixReadFails(json(nullptr), "plant.A", "got null"));
  EXPECT_TRUE(MatrixReadFails(json(true), "plant.A", "got boolean true"));
  EXPECT_TRUE(MatrixReadFails(json::object(), "plant.A", "got an empty object"));
}

TEST(JsonIoRead, RejectsEmptyArray) {
  EXPECT_TRUE(MatrixReadFails(json::array(), "plant.A", "expected a non-empty array of rows"));
}

TEST(JsonIoRead, RejectsFlatArray) {
  // [1, 2] is ambiguous: a row or a column.
  EXPECT_TRUE(MatrixReadFails(json::parse("[1, 2]"), "plant.A",
                              "expected an array of rows (e.g. [[1, 2]])"));
}

TEST(JsonIoRead, RejectsNonArrayRow) {
  EXPECT_TRUE(MatrixReadFails(json::parse("[[1], 2]"), "plant.A[1]",
                              "expected a row (an array of numbers), got number 2"));
}

TEST(JsonIoRead, RejectsEmptyRow) {
  EXPECT_TRUE(MatrixReadFails(json::parse("[[]]"), "plant.A[0]", "expected a non-empty row"));
}

TEST(JsonIoRead, RejectsRaggedRows) {
  EXPECT_TRUE(MatrixReadFails(json::parse("[[1, 2], [3, 4, 5]]"), "plant.A[1]",
                              "expected 2 entries like row 0, got 3"));
}

TEST(JsonIoRead, RejectsNonNumericEntry) {
  EXPECT_TRUE(MatrixReadFails(json::parse(R"([[1, "2"]])"), "plant.A[0][1]",
                              "expected a number, got string \"2\""));
  EXPECT_TRUE(MatrixReadFails(json::parse("[[1, null]]"), "plant.A[0][1]", "got null"));
}

TEST(JsonIoRead, RejectsTooDeepNesting) {
  EXPECT_TRUE(MatrixReadFails(json::parse("[[[1, 2]]]"), "plant.A[0][0]", "nested too deeply"));
}

TEST(JsonIoRead, RejectsNonFiniteEntries) {
  // JSON text has no NaN/Inf literal (and the parser refuses 1e400), but a document built
  // in code can hold them.
  EXPECT_TRUE(MatrixReadFails(json::array({json::array({1.0, kInf})}), "plant.A[0][1]",
                              "must be finite, got inf"));
  EXPECT_TRUE(MatrixReadFails(json::array({json::array({kNaN})}), "plant.A[0][0]",
                              "must be finite, got nan"));
  EXPECT_TRUE(MatrixReadFails(json(-kInf), "plant.A", "must be finite, got -inf"));
}

TEST(JsonIoRead, NumberFromJson) {
  EXPECT_EQ(number_from_json(json(0.25), "loss.p"), 0.25);
  try {
    number_from_json(json("0.25"), "loss.p");
    ADD_FAILURE() << "no InputError";
  } catch (const InputError& error) {
    EXPECT_EQ(std::string(error.what()), "loss.p: expected a number, got string \"0.25\"");
  }
}

TEST(JsonIoWrite, MatrixAsArrayOfRows) {
  Matrix M(2, 3);
  M << 1, 2, 3, 4, 5, 6;
  EXPECT_EQ(matrix_to_json(M), json::parse("[[1, 2, 3], [4, 5, 6]]"));
  EXPECT_EQ(matrix_to_json(Matrix::Constant(1, 1, 2.5)), json::parse("[[2.5]]"));  // not 2.5
}

TEST(JsonIoWrite, RoundTripIsExact) {
  // nlohmann-json prints doubles in shortest round-trip form, so text -> double is exact.
  Matrix M(2, 2);
  M << 0.1, 1.0 / 3.0, -2e-300, 6.02214076e23;
  EXPECT_EQ(matrix_from_json(json::parse(matrix_to_json(M).dump()), "M"), M);
}

TEST(JsonIoWrite, MatrixRejectsNonFinite) {
  Matrix M = Matrix::Zero(2, 2);
  M(1, 0) = kNaN;
  try {
    matrix_to_json(M);
    ADD_FAILURE() << "no logic_error";
  } catch (const std::logic_error& error) {
    EXPECT_EQ(std::string(error.what()), "non-finite value in output matrix");
  }
}

TEST(JsonIoWrite, FiniteNumber) {
  EXPECT_EQ(finite_number(0.5, "rho"), json(0.5));
  try {
    finite_number(kInf, "rho");
    ADD_FAILURE() << "no logic_error";
  } catch (const std::logic_error& error) {
    EXPECT_NE(std::string(error.what()).find("rho"), std::string::npos) << error.what();
  }
}

TEST(JsonIoWrite, NumberOrNull) {
  EXPECT_TRUE(number_or_null(std::nullopt, "p_star").is_null());
  EXPECT_EQ(number_or_null(0.078, "p_star"), json(0.078));
  EXPECT_THROW(number_or_null(kNaN, "p_star"), std::logic_error);
}

TEST(JsonIoDescribe, ShortDescriptions) {
  EXPECT_EQ(internal::describe_json(json::parse("[1, 2, 3]")), "array of 3");
  EXPECT_EQ(internal::describe_json(json(2.5)), "number 2.5");
  EXPECT_EQ(internal::describe_json(json(-3)), "number -3");
  // Long strings are cut at 40 characters.
  EXPECT_EQ(internal::describe_json(json(std::string(50, 'x'))),
            "string \"" + std::string(40, 'x') + "\"...");
}

}  // namespace
}  // namespace covop
