#!/usr/bin/env python3
"""The API reference renders: Doxygen runs on the generated Doxyfile (the `docs` target's)
with every warning an error, into OUT; every public header has a page with its file-level
description; the formulas reach the HTML as LaTeX (MathJax), checked on stein.hpp's
defining equation; the README is the front page and docs/theory.md a page.
Usage: DOXYGEN DOXYFILE OUT ROOT."""
import glob
import html
import os
import subprocess
import sys

STEIN = r"X = s\,F X F^{\mathsf T} + C"


def mangle(path):
    """Doxygen's page name for a file path."""
    return path.replace("_", "__").replace("/", "_2").replace(".", "_8") + ".html"


def main(doxygen, doxyfile, out, root):
    with open(doxyfile, encoding="utf-8") as handle:
        config = handle.read()
    config += f"\nOUTPUT_DIRECTORY = {out}\nWARN_AS_ERROR = FAIL_ON_WARNINGS\nQUIET = YES\n"
    run = subprocess.run([doxygen, "-"], input=config, text=True, capture_output=True)
    failures = []
    warnings = [line for line in (run.stdout + run.stderr).splitlines() if "warning" in line.lower()]
    if run.returncode != 0 or warnings:
        failures.append(f"doxygen exited {run.returncode} with {len(warnings)} warnings:")
        failures += ["  " + line for line in warnings[:40]]
    pages = os.path.join(out, "html")
    headers = sorted(glob.glob(os.path.join(root, "*", "include", "covop", "*", "*.hpp")))
    if not headers:
        failures.append(f"no public headers under {root}")
    for header in headers:
        # Doxygen names a page after the file ("_" -> "__", "/" -> "_2", "." -> "_8"); a
        # name shared by several headers (tolerances.hpp) gets enough of its path to differ.
        library, name = header.split(os.sep)[-2:]
        page = os.path.join(pages, mangle(name))
        if not os.path.exists(page):
            longer = [p for p in glob.glob(os.path.join(pages, "*" + mangle(f"covop/{library}/{name}")))]
            page = longer[0] if len(longer) == 1 else page
        if not os.path.exists(page):
            failures.append(f"{os.path.relpath(header, root)}: no page {os.path.basename(page)}")
            continue
        with open(page, encoding="utf-8") as handle:
            text = handle.read()
        if "Detailed Description" not in text:
            failures.append(f"{os.path.relpath(header, root)}: no file-level description (a /** \\file */ block)")
        if os.path.basename(header) == "stein.hpp" and STEIN not in html.unescape(text):
            failures.append(f"stein_8hpp.html lacks the equation {STEIN}")
    index = os.path.join(pages, "index.html")
    if not os.path.exists(index) or "covop" not in open(index, encoding="utf-8").read():
        failures.append("index.html (the README as front page) missing")
    if not glob.glob(os.path.join(pages, "*theory*.html")):
        failures.append("docs/theory.md has no page")
    for failure in failures:
        print(failure)
    print(f"{len(headers)} public headers, {len(failures)} problems")
    return 1 if failures else 0


if __name__ == "__main__":
    sys.exit(main(*sys.argv[1:5]))
