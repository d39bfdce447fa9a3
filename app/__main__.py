"""`python -m app` = `quadsim-app`."""

from app.server import main

if __name__ == "__main__":
    raise SystemExit(main())
