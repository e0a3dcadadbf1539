#pragma once
/** \file
 * \brief Text helpers for user text covop echoes back: UTF-8 repair, printable one-line
 * text, significant-digit numbers and typo suggestions.
 *
 * User text that covop echoes back (spec names, paths, parser messages) is arbitrary
 * bytes; JSON output needs valid UTF-8 and plot scripts need one line of bounded length.
 */
#include <cstddef>
#include <string>
#include <string_view>

namespace covop {

/// `text` with every byte that is not part of a well-formed UTF-8 sequence (overlong
/// forms, surrogates and code points above U+10FFFF included) written as "\xNN", so the
/// result is valid UTF-8 and still shows which bytes were there.
std::string valid_utf8(std::string_view text);

/// `value` with `digits` significant digits ("%.*g"), for messages and descriptions.
std::string significant(double value, int digits);

/// One line of plain text for a figure title or a report cell: valid_utf8, control
/// characters (U+0000-U+001F, U+007F) replaced by spaces, at most `max_bytes` bytes (cut
/// at a character boundary, "..." appended when cut).
std::string printable_text(std::string_view text, std::size_t max_bytes = 200);

/// The closest of `candidates` to `word` by edit distance (optimal string alignment:
/// a swap of neighbours counts 1; case-insensitive),
/// or "" when none is close enough to be a plausible typo (distance above a third of the
/// word's length, at least 1, at most 3).
std::string closest_match(std::string_view word, const std::string_view* candidates,
                          std::size_t count);

}  // namespace covop
