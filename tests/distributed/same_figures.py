#!/usr/bin/env python3
"""Compares the numbers on the lines of two run logs that match a pattern, line by line, within a relative
tolerance; prints each pair and exits 1 on a difference (or when the lines do not correspond).

    same_figures.py --pattern '^loss: ' --rtol 1e-3 one.txt two.txt
    same_figures.py --pattern '^epoch [0-9]*: ' --numbers 1 --rtol 1e-4 one.txt two.txt   # the second number only
"""
import argparse
import re
import sys

NUMBER = re.compile(r"[-+]?\d+(?:\.\d+)?(?:[eE][-+]?\d+)?")


def figures(path, pattern):
    with open(path) as f:
        return [[float(x) for x in NUMBER.findall(line)] for line in f if re.search(pattern, line)]


def main():
    parser = argparse.ArgumentParser()
    parser.add_argument("--pattern", required=True)
    parser.add_argument("--rtol", type=float, required=True)
    parser.add_argument("--atol", type=float, default=0.0)
    parser.add_argument("--skip", type=int, default=0, help="ignore this many numbers at the end of each line")
    parser.add_argument("--numbers", help="compare only these numbers of each line (0-based, comma-separated)")
    parser.add_argument("one")
    parser.add_argument("two")
    args = parser.parse_args()
    a, b = figures(args.one, args.pattern), figures(args.two, args.pattern)
    if not a or len(a) != len(b):
        sys.exit(f"same_figures: {len(a)} lines match '{args.pattern}' in {args.one}, {len(b)} in {args.two}")
    worst = 0.0
    for line, (x, y) in enumerate(zip(a, b)):
        if len(x) != len(y):
            sys.exit(f"same_figures: line {line} of the matches has {len(x)} numbers in one log, {len(y)} in the other")
        pairs = list(zip(x[: len(x) - args.skip], y[: len(y) - args.skip]))
        if args.numbers:
            pairs = [pairs[int(i)] for i in args.numbers.split(",")]
        for u, v in pairs:
            d = abs(u - v)
            worst = max(worst, d / max(abs(u), 1e-30))
            if d > args.atol + args.rtol * abs(u):
                sys.exit(f"same_figures: '{args.pattern}' line {line}: {u} vs {v} (tolerance {args.rtol:g} relative)")
    print(f"same_figures: {len(a)} line(s) matching '{args.pattern}' agree; largest relative difference {worst:.3g}")


if __name__ == "__main__":
    main()
