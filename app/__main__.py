"""`python -m quadsim_app` = `quadsim-app`: names the extra to install when the app's packages are missing."""

import sys


def main(argv=None) -> int:
    from quadsim.extras import MissingExtra, require

    try:
        require("viser", "app", "quadsim-app")
    except MissingExtra as exc:
        print(f"quadsim-app: error: {exc}", file=sys.stderr)
        return 2
    from quadsim_app.server import main as serve

    return serve(argv)


if __name__ == "__main__":
    raise SystemExit(main())
