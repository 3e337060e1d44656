"""`python -m formation ...` is the `formation` command line (the orchestrator also starts its
plant and agent processes this way from Python: `python -m formation __plant`). Lean on
purpose: it imports the extension and nothing heavy."""

import sys


def main() -> None:
    """Runs the command line with this process's arguments and exits with its code."""
    from formation._args import load_core

    sys.exit(load_core().cli_main(["formation", *sys.argv[1:]]))


if __name__ == "__main__":
    main()
