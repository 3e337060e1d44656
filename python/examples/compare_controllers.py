"""Runs the three follower schemes on a short chain and prints their errors side by side.

    python examples/compare_controllers.py [--scenario chain-10] [--duration 20]

Each scheme (`paper` as printed, `corrected`, `unified`) runs in-process into a temporary
folder; the table holds, over the followers of each run's summary.json, the mean and largest
RMS separation error [px], the mean RMS bearing error [rad], the largest final separation error
[px] and how many followers settled.
"""

from __future__ import annotations

import argparse
import statistics
import tempfile
from pathlib import Path

import formation

SCHEMES = ("paper", "corrected", "unified")


def scheme_row(scheme: str, scenario: str, duration: float, root: Path) -> list[str]:
    """One table row: the scheme's run summarised, or why it has none."""
    try:
        run = formation.run(scenario, out=root / scheme, plots=False, scheme=scheme,
                            duration=duration)
    except formation.Diverged as e:
        return [scheme, f"diverged: robot {e.robot} at step {e.step} ({e.quantity})"]
    followers = run.summary["followers"]
    rms_l = [f["rms_err_l"] for f in followers]
    settled = sum(f["settling_time_s"] is not None for f in followers)
    return [scheme, f"{statistics.fmean(rms_l):.2f}", f"{max(rms_l):.2f}",
            f"{statistics.fmean(f['rms_err_phi'] for f in followers):.4f}",
            f"{max(abs(f['final_err_l']) for f in followers):.2f}",
            f"{settled}/{len(followers)}"]


def print_table(rows: list[list[str]]) -> None:
    """Prints rows under the header, columns padded to their widest cell."""
    header = ["scheme", "mean rms e_l [px]", "max rms e_l [px]", "mean rms e_phi [rad]",
              "max |final e_l| [px]", "settled"]
    width = [max(len(r[i]) for r in [header, *rows] if i < len(r)) for i in range(len(header))]
    for r in [header, *rows]:
        print("  ".join(c.rjust(width[i]) if i else c.ljust(width[i]) for i, c in enumerate(r)))


def main() -> int:
    """Parses the options, runs every scheme, prints the table; exit code 0."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scenario", default="chain-10", help="shipped name or TOML file")
    parser.add_argument("--duration", type=float, default=20.0, help="simulated time [s]")
    args = parser.parse_args()
    with tempfile.TemporaryDirectory(prefix="formation-compare-") as tmp:
        rows = [scheme_row(s, args.scenario, args.duration, Path(tmp)) for s in SCHEMES]
    print(f"{args.scenario}, {args.duration:g} s")
    print_table(rows)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
