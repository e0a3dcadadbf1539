#include "covop/core/text.hpp"

#include <algorithm>
#include <cctype>
#include <cstdio>
#include <vector>

namespace covop {
namespace {

/// Length of the well-formed UTF-8 sequence starting at text[i], 0 when it is not one
/// (the byte ranges of the Unicode standard, table 3-7).
std::size_t sequence_length(std::string_view text, std::size_t i) {
  const auto byte = [&](std::size_t k) { return static_cast<unsigned char>(text[k]); };
  const unsigned char b0 = byte(i);
  if (b0 < 0x80) return 1;
  const std::size_t left = text.size() - i;
  const auto in = [](unsigned char b, unsigned char lo, unsigned char hi) { return b >= lo && b <= hi; };
  if (in(b0, 0xC2, 0xDF)) return left >= 2 && in(byte(i + 1), 0x80, 0xBF) ? 2 : 0;
  if (in(b0, 0xE0, 0xEF)) {
    if (left < 3) return 0;
    const unsigned char lo = b0 == 0xE0 ? 0xA0 : 0x80, hi = b0 == 0xED ? 0x9F : 0xBF;
    return in(byte(i + 1), lo, hi) && in(byte(i + 2), 0x80, 0xBF) ? 3 : 0;
  }
  if (in(b0, 0xF0, 0xF4)) {
    if (left < 4) return 0;
    const unsigned char lo = b0 == 0xF0 ? 0x90 : 0x80, hi = b0 == 0xF4 ? 0x8F : 0xBF;
    return in(byte(i + 1), lo, hi) && in(byte(i + 2), 0x80, 0xBF) && in(byte(i + 3), 0x80, 0xBF) ? 4
                                                                                                 : 0;
  }
  return 0;
}

std::string hex_byte(unsigned char b) {
  char buffer[8];
  std::snprintf(buffer, sizeof buffer, "\\x%02X", b);
  return buffer;
}

}  // namespace

std::string significant(double value, int digits) {
  char buffer[48];
  std::snprintf(buffer, sizeof buffer, "%.*g", digits, value);
  return buffer;
}

std::string valid_utf8(std::string_view text) {
  std::string out;
  out.reserve(text.size());
  for (std::size_t i = 0; i < text.size();) {
    const std::size_t length = sequence_length(text, i);
    if (length == 0) {
      out += hex_byte(static_cast<unsigned char>(text[i]));
      ++i;
    } else {
      out.append(text.substr(i, length));
      i += length;
    }
  }
  return out;
}

std::string printable_text(std::string_view text, std::size_t max_bytes) {
  const std::string clean = valid_utf8(text);
  std::string out;
  bool cut = false;
  for (std::size_t i = 0; i < clean.size();) {
    const std::size_t length = std::max<std::size_t>(1, sequence_length(clean, i));
    if (out.size() + length > max_bytes) {
      cut = true;
      break;
    }
    const auto b = static_cast<unsigned char>(clean[i]);
    if (length == 1 && (b < 0x20 || b == 0x7F)) out += ' ';
    else out.append(clean, i, length);
    i += length;
  }
  if (cut) out += "...";
  return out;
}

std::string closest_match(std::string_view word, const std::string_view* candidates,
                          std::size_t count) {
  const auto lower = [](char c) { return static_cast<char>(std::tolower(static_cast<unsigned char>(c))); };
  // Long words are not typos of short keys; also bounds the quadratic work.
  if (word.empty() || word.size() > 64) return "";
  std::string best;
  std::size_t best_distance = std::min<std::size_t>(3, std::max<std::size_t>(1, word.size() / 3));
  bool found = false;
  // Optimal string alignment distance: insertions, deletions, substitutions and
  // transpositions of neighbours ("modle" -> "model") each cost 1.
  std::vector<std::size_t> before, previous, row;
  for (std::size_t c = 0; c < count; ++c) {
    const std::string_view candidate = candidates[c];
    before.assign(candidate.size() + 1, 0);
    previous.resize(candidate.size() + 1);
    row.resize(candidate.size() + 1);
    for (std::size_t j = 0; j <= candidate.size(); ++j) previous[j] = j;
    for (std::size_t i = 1; i <= word.size(); ++i) {
      row[0] = i;
      for (std::size_t j = 1; j <= candidate.size(); ++j) {
        const bool differ = lower(word[i - 1]) != lower(candidate[j - 1]);
        row[j] = std::min({previous[j] + 1, row[j - 1] + 1, previous[j - 1] + (differ ? 1 : 0)});
        if (i > 1 && j > 1 && lower(word[i - 1]) == lower(candidate[j - 2]) &&
            lower(word[i - 2]) == lower(candidate[j - 1])) {
          row[j] = std::min(row[j], before[j - 2] + 1);
        }
      }
      before = previous;
      std::swap(row, previous);
    }
    const std::size_t distance = previous[candidate.size()];
    if (distance <= best_distance && (!found || distance < best_distance)) {
      best = std::string(candidate);
      best_distance = distance;
      found = true;
    }
  }
  return best;
}

}  // namespace covop
