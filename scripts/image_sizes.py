"""Where the bytes of a Python environment go: one line per installed distribution, MB.

    python scripts/image_sizes.py /opt/qpkin [--top 25]

Sums the files each distribution's RECORD lists and that exist (pip lists the `.pyc` files it
compiles there too; files deleted after the install count for nothing), largest first, then
the files that no distribution lists (e.g. the numba cache), then the total. Stdlib only, so it
runs inside the image.
"""

from __future__ import annotations

import argparse
import csv
import os
import sys
from pathlib import Path


def distribution_sizes(prefix: Path) -> tuple[dict[str, int], int, int]:
    """(bytes per distribution, bytes of files no RECORD lists, total bytes under prefix)."""
    sizes: dict[str, int] = {}
    claimed: set[Path] = set()
    for record in prefix.glob("lib/python*/site-packages/*.dist-info/RECORD"):
        site = record.parent.parent
        name = record.parent.name.split("-")[0].lower().replace("_", "-")
        total = 0
        with record.open(newline="") as f:
            for row in csv.reader(f):
                if not row:
                    continue
                path = (site / row[0]).resolve()
                if path in claimed or not path.is_file():
                    continue
                claimed.add(path)
                total += path.stat().st_size
        sizes[name] = sizes.get(name, 0) + total
    everything = 0
    unclaimed = 0
    for dirpath, _dirs, files in os.walk(prefix):
        for fname in files:
            p = Path(dirpath, fname)
            if p.is_symlink():
                continue
            n = p.stat().st_size
            everything += n
            if p.resolve() not in claimed:
                unclaimed += n
    return sizes, unclaimed, everything


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("prefix", type=Path)
    parser.add_argument("--top", type=int, default=25)
    args = parser.parse_args(argv)
    sizes, unclaimed, total = distribution_sizes(args.prefix)
    ranked = sorted(sizes.items(), key=lambda kv: -kv[1])
    for name, n in ranked[: args.top]:
        print(f"{name:28s} {n / 1e6:7.1f}")
    rest = sum(n for _, n in ranked[args.top :])
    if rest:
        print(f"{f'{len(ranked) - args.top} more':28s} {rest / 1e6:7.1f}")
    print(f"{'(in no RECORD)':28s} {unclaimed / 1e6:7.1f}")
    print(f"{'total':28s} {total / 1e6:7.1f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
