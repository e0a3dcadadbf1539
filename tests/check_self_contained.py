#!/usr/bin/env python3
"""The code base stands on its own: no source, test, doc or data file cites a document
that is not in the repository (the planning notes it grew from, or its issue numbers).
It names docs/ sections or states the reason itself instead. Usage: ROOT."""
import os
import re
import sys

# Spelled in pieces so that this file does not match itself.
PATTERN = re.compile(r"\b[Ii]ssues? #?[0-9]|" + "DESIGN" + r"\.md|" + "STYLE" + r"\.md|\.\./" + "shared/|"
                     # a possessive or plural mention of the tracker, and names built on it
                     + r"\b[Tt]he (project's )?" + "issue" + r"('s|s)?\b|\bin the " + "issue" + r"s\b|\b" + "Issue" + r"[A-Z]\w")
SKIP_DIRS = {".git", "node_modules", "__pycache__"}
TEXT = {".cpp", ".hpp", ".h", ".py", ".md", ".txt", ".json", ".cmake", ".in", ".sh", ".gp", ""}


def main(root):
    hits = []
    for folder, dirs, files in os.walk(root):
        dirs[:] = [d for d in dirs if d not in SKIP_DIRS and not d.startswith("build")]
        for name in files:
            path = os.path.join(folder, name)
            if os.path.splitext(name)[1] not in TEXT or os.path.islink(path):
                continue
            try:
                with open(path, encoding="utf-8") as handle:
                    for number, line in enumerate(handle, 1):
                        # Upstream projects' own trackers (e.g. "NLopt issue #370") are public.
                        if PATTERN.search(line) and "NLopt issue" not in line:
                            hits.append(f"{os.path.relpath(path, root)}:{number}: {line.strip()[:120]}")
            except (UnicodeDecodeError, OSError):
                continue
    for hit in hits:
        print(hit)
    print(f"{len(hits)} references to documents outside the repository")
    return 1 if hits else 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1] if len(sys.argv) > 1 else "."))
