"""Screenshots of the app's default page for the README: docs/img/app-1600x1000.png and
app-1280x800.png (headless Chromium through Playwright against an app served on a free port).

    python scripts/screenshots.py [--out docs/img]
"""

from __future__ import annotations

import argparse
import re
from pathlib import Path

CHROMIUM = "/usr/bin/chromium"
ARGS = ["--headless=new", "--no-sandbox", "--use-angle=swiftshader", "--enable-unsafe-swiftshader"]
SIZES = ((1600, 1000), (1280, 800))


def main() -> int:
    from playwright.sync_api import sync_playwright

    from quadsim_app.server import create_app

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default=str(Path(__file__).resolve().parent.parent / "docs" / "img"))
    out = Path(ap.parse_args().out)
    out.mkdir(parents=True, exist_ok=True)
    app = create_app("127.0.0.1", 0)
    try:
        with sync_playwright() as p:
            browser = p.chromium.launch(executable_path=CHROMIUM, args=ARGS, headless=True)
            for w, h in SIZES:
                page = browser.new_page(viewport={"width": w, "height": h})
                page.goto(app.url, timeout=120_000)
                page.get_by_text(re.compile(r"MSE \S+ m²")).first.wait_for(timeout=300_000)
                page.wait_for_timeout(3000)  # the plots and the 3D view draw
                for button in page.get_by_role("button", name=re.compile("close", re.I)).all():
                    button.click()  # the "software WebGL" notice
                page.screenshot(path=str(out / f"app-{w}x{h}.png"))
                page.close()
            browser.close()
    finally:
        app.stop()
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
