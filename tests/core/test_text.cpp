// Tests of core/text: UTF-8 repair, one-line printable text, the typo guess, and the
// one format of option validation messages (core/option_error.hpp).
#include <gtest/gtest.h>

#include <cstdint>
#include <limits>
#include <stdexcept>
#include <string>
#include <string_view>
#include <vector>

#include <nlohmann/json.hpp>

#include "covop/core/option_error.hpp"
#include "covop/core/text.hpp"

namespace covop {
namespace {

bool ValidJsonString(const std::string& text) {
  try {
    (void)nlohmann::json(text).dump();  // throws type_error 316 on invalid UTF-8
    return true;
  } catch (const nlohmann::json::exception&) {
    return false;
  }
}

TEST(Text, ValidUtf8KeepsGoodTextAndEscapesBadBytes) {
  EXPECT_EQ(valid_utf8("plain ascii"), "plain ascii");
  EXPECT_EQ(valid_utf8("caf\xc3\xa9 \xe2\x82\xac \xf0\x9f\x98\x80"), "caf\xc3\xa9 \xe2\x82\xac \xf0\x9f\x98\x80");
  EXPECT_EQ(valid_utf8("a\xff" "b"), "a\\xFFb");
  // A lead byte cut off (0xC3 without its continuation), an overlong '/' (C0 AF), a UTF-16
  // surrogate encoded in UTF-8 (ED A0 80) and a code point above U+10FFFF (F4 90 80 80):
  // all ill-formed by the Unicode standard's table 3-7.
  for (const std::string bad : {"\xc3", "\xc0\xaf", "\xed\xa0\x80", "\xf4\x90\x80\x80", "\x80"}) {
    const std::string fixed = valid_utf8(bad);
    EXPECT_TRUE(ValidJsonString(fixed)) << fixed;
    EXPECT_NE(fixed.find("\\x"), std::string::npos) << fixed;
  }
}

TEST(Text, PrintableTextIsOneBoundedLine) {
  EXPECT_EQ(printable_text("x\n!touch INJECTED\n#"), "x !touch INJECTED #");
  EXPECT_EQ(printable_text("tab\there\x7f"), "tab here ");
  EXPECT_EQ(printable_text(std::string(500, 'a'), 10), "aaaaaaaaaa...");
  // Cut at a character boundary: 3 two-byte characters do not fit in 5 bytes, 2 do.
  EXPECT_EQ(printable_text("\xc3\xa9\xc3\xa9\xc3\xa9", 5), "\xc3\xa9\xc3\xa9...");
  EXPECT_TRUE(ValidJsonString(printable_text(std::string(300, '\xff'))));
}

TEST(Text, ClosestMatchFindsTyposOnly) {
  const std::vector<std::string_view> commands = {"analyze", "lyapunov", "region", "curves",
                                                  "simulate", "design", "identify", "verify", "bench"};
  EXPECT_EQ(closest_match("analyse", commands.data(), commands.size()), "analyze");
  EXPECT_EQ(closest_match("simualte", commands.data(), commands.size()), "simulate");
  EXPECT_EQ(closest_match("VERIFY", commands.data(), commands.size()), "verify");
  EXPECT_EQ(closest_match("frobnicate", commands.data(), commands.size()), "");
  EXPECT_EQ(closest_match("", commands.data(), commands.size()), "");
}

// Every options struct's validate() reports "Struct.member: rule, got value": the value in
// its shortest round-trip form (a double) or as an integer (any integer type), and the
// field on its own for front ends that word it as their own (the CLI as a flag).
TEST(OptionError, OneFormatForEveryValueType) {
  const InputError fraction = option_error("DesignOptions.delta", "must be in [0, 1)", 1.5);
  EXPECT_STREQ(fraction.what(), "DesignOptions.delta: must be in [0, 1), got 1.5");
  EXPECT_EQ(fraction.field(), "DesignOptions.delta");
  EXPECT_EQ(fraction.rule(), "must be in [0, 1), got 1.5");
  EXPECT_STREQ(option_error("DareOptions.tolerance", "must be > 0", 0.1).what(), "DareOptions.tolerance: must be > 0, got 0.1");
  EXPECT_STREQ(option_error("SwitchSampling.paths", "must be >= 1", std::int64_t{-3}).what(),
               "SwitchSampling.paths: must be >= 1, got -3");
  EXPECT_STREQ(option_error("MarkovRegionOptions.grid", "must be in [2, 5000]", 1).what(),
               "MarkovRegionOptions.grid: must be in [2, 5000], got 1");
  EXPECT_STREQ(option_error("SwitchSampling.record_steps", "must not be empty").what(),
               "SwitchSampling.record_steps: must not be empty");
  // An InputError is a std::invalid_argument: callers that catch that keep working.
  EXPECT_THROW(throw option_error("A.b", "must be finite", std::numeric_limits<double>::infinity()),
               std::invalid_argument);
}

}  // namespace
}  // namespace covop
