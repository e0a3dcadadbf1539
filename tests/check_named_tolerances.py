#!/usr/bin/env python3
"""Tolerances have names. In the libraries (core/, lyapunov/, design/) every tolerance,
floor and convergence threshold is a named constant with its reason in the library's
tolerances.hpp: no bare 1e-N literal appears in code outside those headers, and machine
epsilon is std::numeric_limits<double>::epsilon(), never spelled out. Comments and
string literals are not code and may quote numbers. In the tests (tests/**/*.cpp, *.hpp) every
tolerance inside a GoogleTest assertion (the argument list of an EXPECT_* or ASSERT_* macro,
multi-line calls included) is a named constant from tests/support/tolerances.hpp; inputs
outside assertions may stay literal. Usage: ROOT."""
import os
import re
import sys

LIBRARIES = ("core", "lyapunov", "design")
BARE = re.compile(r"(?<![\w.])1e-\d+")
# Machine epsilon written by hand (2.220446049250313e-16, 2.22e-16, ...).
EPSILON = re.compile(r"(?<![\w.])2\.22\d*e-16")


def code_only(text):
    """The text with comments, string and character literals blanked (lines kept)."""
    out, i, n = [], 0, len(text)
    while i < n:
        if text.startswith("//", i):
            j = text.find("\n", i)
            j = n if j < 0 else j
        elif text.startswith("/*", i):
            j = text.find("*/", i + 2)
            j = n if j < 0 else j + 2
        elif text[i] == '"' or (text[i] == "'" and not (i > 0 and text[i - 1].isalnum())):
            quote, j = text[i], i + 1
            while j < n and text[j] != quote:
                j += 2 if text[j] == "\\" else 1
            j += 1
        else:
            out.append(text[i])
            i += 1
            continue
        out.append(re.sub(r"[^\n]", " ", text[i:j]))
        i = j
    return "".join(out)


def scan(path, patterns):
    with open(path, encoding="utf-8") as handle:
        text = handle.read()
    raw = text.split("\n")
    hits = []
    for number, line in enumerate(code_only(text).split("\n"), 1):
        if any(p.search(line) for p in patterns):
            hits.append(f"{path}:{number}: {raw[number - 1].strip()[:120]}")
    return hits


def library_hits(root):
    hits = []
    for library in LIBRARIES:
        for folder, _, files in os.walk(os.path.join(root, library)):
            for name in sorted(files):
                if name.endswith((".hpp", ".cpp", ".h")) and name != "tolerances.hpp":
                    hits += scan(os.path.join(folder, name), (BARE, EPSILON))
    return hits


# The start of a GoogleTest assertion macro call: EXPECT_NEAR(, ASSERT_LE (, ...
ASSERTION = re.compile(r"(?<![\w])(?:EXPECT|ASSERT)_[A-Z0-9_]+\s*\(")
TEST_TOLERANCES = os.path.join("tests", "support", "tolerances.hpp")


def assertion_spans(code):
    """(start, end) offsets of each assertion macro's argument list in comment-free code."""
    spans = []
    for match in ASSERTION.finditer(code):
        depth, i = 1, match.end()
        while i < len(code) and depth:
            depth += {"(": 1, ")": -1}.get(code[i], 0)
            i += 1
        spans.append((match.end(), i - 1))
    return spans


def test_hits(root):
    """Bare 1e-N literals inside EXPECT_*/ASSERT_* argument lists under tests/."""
    hits = []
    skip = os.path.normpath(os.path.join(root, TEST_TOLERANCES))
    for folder, dirs, files in os.walk(os.path.join(root, "tests")):
        dirs.sort()
        for name in sorted(files):
            path = os.path.join(folder, name)
            if not name.endswith((".cpp", ".hpp")) or os.path.normpath(path) == skip:
                continue
            with open(path, encoding="utf-8") as handle:
                text = handle.read()
            code, raw = code_only(text), text.split("\n")
            lines = set()
            for start, end in assertion_spans(code):
                for literal in BARE.finditer(code, start, end):
                    lines.add(code.count("\n", 0, literal.start()) + 1)
            hits += [f"{path}:{number}: {raw[number - 1].strip()[:120]}" for number in sorted(lines)]
    return hits


def relative(hit, root):
    """The hit with its path relative to ROOT (only the path: the quoted code stays as is)."""
    path, rest = hit.split(":", 1)
    return (os.path.relpath(path, root) if path.startswith(root) else path) + ":" + rest


def main(root):
    hits = library_hits(root)
    for hit in hits:
        print(relative(hit, root))
    print(f"{len(hits)} unnamed tolerances")
    tests = test_hits(root)
    for hit in tests:
        print(relative(hit, root))
    print(f"{len(tests)} bare tolerances in test assertions (name them in {TEST_TOLERANCES})")
    return 1 if hits or tests else 0


if __name__ == "__main__":
    sys.exit(main(os.path.abspath(sys.argv[1] if len(sys.argv) > 1 else ".")))
