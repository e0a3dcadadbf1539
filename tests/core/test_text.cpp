// Tests of core/text: UTF-8 repair, one-line printable text, and the typo guess.
#include <gtest/gtest.h>

#include <string>
#include <string_view>
#include <vector>

#include <nlohmann/json.hpp>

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

}  // namespace
}  // namespace covop
