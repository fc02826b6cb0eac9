"""Puts a Markdown fragment between the `<!-- bench:NAME -->` and `<!-- /bench:NAME -->` markers
of a file, replacing what was there.

    python3 scripts/bench/rewrite.py BENCHMARKS.md target/bench/NAME.md NAME
"""

import sys


def main() -> None:
    path, frag, name = sys.argv[1:4]
    text = open(path, encoding="utf-8").read()
    body = open(frag, encoding="utf-8").read().strip("\n")
    start, end = f"<!-- bench:{name} -->", f"<!-- /bench:{name} -->"
    i, j = text.find(start), text.find(end)
    if i < 0 or j < i:
        sys.exit(f"rewrite: {path} has no '{start}' ... '{end}' block")
    text = text[: i + len(start)] + "\n" + body + "\n" + text[j:]
    open(path, "w", encoding="utf-8").write(text)
    print(f"rewrote the {name} block of {path}", file=sys.stderr)


if __name__ == "__main__":
    main()
