"""Compares two run folders made by different builds (see tests/compare-builds).

States and commands: the log.csv columns both builds write (step, robot, x .. parent_age), as
text, row by row. Summary: every key of summary.json present in both, recursively, exactly.
Prints what differs and exits 1, or exits 0 when everything matches.
"""

import csv
import json
import sys

LOGGED = ["step", "robot", "x", "y", "theta", "v", "w", "a_v", "a_w", "mode", "v_d", "w_d",
          "r_v", "r_w", "tau_l", "tau_a", "m_hat", "i_hat", "parent_age"]


# How a run was made, not what it computed: its command line (which names its own folder) and
# its process layout (builds may host robots differently: since issue 15, 100 robots run in 2
# agent processes by default, not 100).
NOT_RESULTS = {".provenance", ".processes"}


def rows(path):
    with open(path, newline="") as f:
        reader = csv.reader(f)
        head = next(reader)
        idx = [head.index(c) for c in LOGGED]
        for row in reader:
            yield [row[i] for i in idx]


def compare_logs(a, b):
    n = 0
    for n, (ra, rb) in enumerate(zip(rows(a), rows(b), strict=True), start=1):
        if ra != rb:
            diff = [f"{c}: {x} != {y}" for c, x, y in zip(LOGGED, ra, rb) if x != y]
            print(f"  log row {n}: " + "; ".join(diff))
            return False
    print(f"  log: {n} rows equal", end="")
    return True


def compare_json(a, b, path, only):
    """Equal where both have a key; collects keys only one side has into `only`."""
    if path in NOT_RESULTS:
        only.append(f"{path} (not compared)")
        return True
    if isinstance(a, dict) and isinstance(b, dict):
        ok = True
        for k in sorted(a.keys() | b.keys()):
            if k in a and k in b:
                ok &= compare_json(a[k], b[k], f"{path}.{k}", only)
            else:
                only.append(f"{path}.{k} ({'old' if k in a else 'new'})")
        return ok
    if isinstance(a, list) and isinstance(b, list) and len(a) == len(b):
        return all(compare_json(x, y, f"{path}[{i}]", only) for i, (x, y) in enumerate(zip(a, b)))
    if a != b:
        print(f"  summary{path}: {a!r} != {b!r}")
        return False
    return True


def main(old, new):
    ok = compare_logs(f"{old}/log.csv", f"{new}/log.csv")
    only = []
    with open(f"{old}/summary.json") as fa, open(f"{new}/summary.json") as fb:
        ok &= compare_json(json.load(fa), json.load(fb), "", only)
    print(f"; summary equal where both have it (in one only: {', '.join(only) or 'none'})")
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main(sys.argv[1], sys.argv[2]))
