#pragma once
// What every notebook shares, written as an outside user of covop would: command-line
// handling (--small for CI's quick mode, --out DIR), CSV and markdown writers, and
// gnuplot figures rendered to PNG and SVG. Header-only; depends on the standard library.
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <iomanip>
#include <iostream>
#include <sstream>
#include <stdexcept>
#include <string>
#include <vector>

namespace notebook {

namespace fs = std::filesystem;

class Notebook {
 public:
  /// Usage: NAME [--small] [--out DIR] (default DIR: out/NAME).
  Notebook(std::string name, int argc, char** argv) : name_(std::move(name)) {
    out_ = fs::path("out") / name_;
    for (int i = 1; i < argc; ++i) {
      const std::string arg = argv[i];
      if (arg == "--small") {
        small_ = true;
      } else if (arg == "--out" && i + 1 < argc) {
        out_ = argv[++i];
      } else {
        std::cerr << name_ << ": usage: " << name_ << " [--small] [--out DIR]\n";
        std::exit(2);
      }
    }
    fs::create_directories(out_);
  }

  bool small() const { return small_; }
  const fs::path& out() const { return out_; }
  const std::string& name() const { return name_; }

  /// Writes out/NAME.csv from a header and rows of numbers (17 significant digits). An
  /// empty row writes an empty line (gnuplot's block separator for image/pm3d data).
  void csv(const std::string& file, const std::string& header, const std::vector<std::vector<double>>& rows) const {
    std::ofstream f(out_ / file);
    f << header << "\n" << std::setprecision(17);
    for (const auto& row : rows) {
      for (std::size_t j = 0; j < row.size(); ++j) f << (j ? "," : "") << row[j];
      f << "\n";
    }
    if (!f) throw std::runtime_error("cannot write " + (out_ / file).string());
  }

  /// Renders STEM.png and STEM.svg with gnuplot from `script` (data paths relative to the
  /// output folder). Without gnuplot the .gp script is kept and the reason printed.
  bool figure(const std::string& stem, const std::string& script, const std::string& size = "900,600") const {
    const fs::path gp = out_ / (stem + ".gp");
    std::ofstream f(gp);
    // The script runs once per terminal: `replot` would redraw only the last panel of a
    // multiplot. `reset` between them restores the state the script set.
    f << "set terminal pngcairo size " << size << " noenhanced font ',11'\nset output '" << stem << ".png'\n"
      << script << "\nunset multiplot\nunset output\nreset\nset terminal svg size " << size
      << " noenhanced font 'sans,11'\nset output '" << stem << ".svg'\n" << script
      << "\nunset multiplot\nunset output\n";
    f.close();
    const std::string command = "cd '" + out_.string() + "' && gnuplot '" + stem + ".gp' 2>gnuplot-" + stem + ".log";
    const bool ok = std::system(command.c_str()) == 0 && fs::exists(out_ / (stem + ".png")) &&
                    fs::exists(out_ / (stem + ".svg"));
    if (!ok) std::cerr << name_ << ": gnuplot did not render " << stem << " (see " << (out_ / ("gnuplot-" + stem + ".log")) << ")\n";
    return ok;
  }

  /// Appends to out/NAME.md, the notebook's short report with its numbers.
  void markdown(const std::string& text) {
    report_ << text;
    std::ofstream f(out_ / (name_ + ".md"));
    f << report_.str();
  }

 private:
  std::string name_;
  fs::path out_;
  bool small_ = false;
  std::ostringstream report_;
};

/// Where the example specs live: $COVOP_EXAMPLES, else examples/ of the source tree the
/// notebooks are built from (this header is notebooks_cpp/common/notebook.hpp).
inline fs::path examples_folder() {
  if (const char* env = std::getenv("COVOP_EXAMPLES")) return env;
  return fs::path(__FILE__).parent_path().parent_path().parent_path() / "examples";
}

/// "0.0782851817335": 12 significant digits.
inline std::string number(double value, int digits = 12) {
  std::ostringstream s;
  s << std::setprecision(digits) << value;
  return s.str();
}

}  // namespace notebook
