#!/usr/bin/env python3
"""Library messages do not speak CLI. The libraries (core/, lyapunov/, design/) name the
option an error or a note is about by its struct and member ("DesignOptions.margin"; see
core/include/covop/core/option_error.hpp); the CLI words those as its flags. So no string
literal in library code names a command-line flag ("--margin") or a covop command line
("covop design ..."). Comments may. Usage: ROOT."""
import os
import re
import sys

LIBRARIES = ("core", "lyapunov", "design")
FLAG = re.compile(r"(?<![\w-])--[a-z][a-z-]*|\bcovop (analyze|lyapunov|region|curves|simulate|design|identify|verify|bench)\b")


def string_literals(text):
    """(line, literal) for every string literal in C++ code outside comments."""
    out, i, n, line = [], 0, len(text), 1
    while i < n:
        if text.startswith("//", i):
            j = text.find("\n", i)
            i = n if j < 0 else j
        elif text.startswith("/*", i):
            j = text.find("*/", i + 2)
            j = n if j < 0 else j + 2
            line += text.count("\n", i, j)
            i = j
        elif text.startswith('R"', i) and (i == 0 or not text[i - 1].isalnum()):
            delimiter = text[i + 2:text.find("(", i)]
            end = text.find(")" + delimiter + '"', i)
            out.append((line, text[i:end]))
            line += text.count("\n", i, end)
            i = end + len(delimiter) + 2
        elif text[i] == '"':
            j = i + 1
            while j < n and text[j] != '"':
                j += 2 if text[j] == "\\" else 1
            out.append((line, text[i + 1:j]))
            i = j + 1
        elif text[i] == "'" and not (i > 0 and text[i - 1].isalnum()):
            j = i + 1
            while j < n and text[j] != "'":
                j += 2 if text[j] == "\\" else 1
            i = j + 1
        else:
            if text[i] == "\n":
                line += 1
            i += 1
    return out


def main(root):
    hits = []
    for library in LIBRARIES:
        for folder, _, files in os.walk(os.path.join(root, library)):
            for name in sorted(files):
                if not name.endswith((".hpp", ".cpp", ".h")):
                    continue
                path = os.path.join(folder, name)
                with open(path, encoding="utf-8") as handle:
                    for line, literal in string_literals(handle.read()):
                        if FLAG.search(literal):
                            hits.append(f"{os.path.relpath(path, root)}:{line}: \"{literal[:100]}\"")
    for hit in hits:
        print(hit)
    print(f"{len(hits)} library messages naming a command-line flag or command")
    return 1 if hits else 0


if __name__ == "__main__":
    sys.exit(main(os.path.abspath(sys.argv[1] if len(sys.argv) > 1 else ".")))
