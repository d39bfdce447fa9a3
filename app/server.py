"""Entry point of `quadsim-app` (placeholder until the app issue lands)."""

import sys


def main(argv=None) -> int:
    print("quadsim-app: the browser app is not built yet (see the app issue); "
          "use `quadsim run` for the headless simulator.", file=sys.stderr)
    return 1


if __name__ == "__main__":
    raise SystemExit(main())
