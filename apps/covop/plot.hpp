#pragma once
// The one place where covop draws: gnuplot scripts that render PNG (for people), SVG
// and PDF (for papers and reports; gnuplot's pdfcairo terminal) from data files written
// beside them. Where gnuplot is
// missing the data and the .gp script are still written, with a note on how to render.
#include <cstddef>
#include <filesystem>
#include <string>

namespace covop::app::plot {

struct Figure {
  std::string name;    ///< file stem: NAME.gp, NAME.png, NAME.svg, NAME.pdf in the output folder
  std::string script;  ///< gnuplot commands that draw the plot (data paths relative to the folder)
};

struct Rendered {
  bool rendered = false;  ///< PNG, SVG and PDF exist
  std::string message;    ///< why not, and how to render by hand
};

bool gnuplot_available();

/// Writes DIR/NAME.gp (PNG, then SVG and PDF terminals around `script`) and runs gnuplot in DIR.
/// A gnuplot failure is reported in the message, never silently ignored.
Rendered render(const std::filesystem::path& dir, const Figure& figure);

/// Longest text quoted into a script (titles, labels), in bytes.
inline constexpr std::size_t kMaxTextBytes = 200;

/// Quotes a string for a gnuplot script ('...'): one line (control characters become
/// spaces, invalid UTF-8 is escaped), at most kMaxTextBytes, quotes doubled. Safe for any
/// user text: nothing in it can end the string or run a command.
std::string quoted(const std::string& text);

/// For a plot whose x axis is the step k: a second x axis on top in seconds, t = k Ts
/// (gnuplot's `set link x2`), when the spec gives the sample time Ts > 0; "" otherwise.
std::string seconds_axis(double Ts);

}  // namespace covop::app::plot
