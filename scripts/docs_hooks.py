"""mkdocs hooks (mkdocs.yml `hooks:`): the examples run when the docs are built.

A page marks an example with a line `<!-- example: NAME.py -->`; the build runs
`examples/NAME.py` once (in a fresh folder, in the interpreter that runs mkdocs), and the line
becomes the script's source, what it printed, and every PNG it wrote (added to the site beside the
page). A failing example fails the build, so the docs never show output the code no longer gives.
What each example printed and every file it wrote are also kept in the site's `_examples/NAME/`
(`stdout.txt` beside the files): tests/test_docs.py checks them there instead of running the
examples a second time.
"""

from __future__ import annotations

import os
import re
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from mkdocs.structure.files import File

REPO = Path(__file__).resolve().parents[1]
MARK = re.compile(r"^<!-- example: ([\w.-]+\.py) -->$", re.M)
_runs: dict[str, dict] = {}


def _run(name: str) -> dict:
    """Run examples/NAME once per build: its stdout, the PNGs it wrote and how long it took."""
    if name not in _runs:
        script = REPO / "examples" / name
        with tempfile.TemporaryDirectory(prefix="quadsim-example-") as cwd:
            env = dict(os.environ, PYTHONPATH=str(REPO) + os.pathsep + os.environ.get("PYTHONPATH", ""))
            t0 = time.perf_counter()
            p = subprocess.run([sys.executable, str(script)], cwd=cwd, capture_output=True, text=True, timeout=600,
                               env=env)
            if p.returncode != 0:
                raise RuntimeError(f"examples/{name} failed (exit {p.returncode}):\n{p.stderr[-3000:]}")
            written = {f.name: f.read_bytes() for f in sorted(Path(cwd).iterdir()) if f.is_file()}
        pngs = {n: data for n, data in written.items() if n.endswith(".png")}
        _runs[name] = {"stdout": p.stdout, "pngs": pngs, "files": written, "s": time.perf_counter() - t0}
    return _runs[name]


def on_files(files, config):
    """Run the examples the pages name and add the figures they draw to the site."""
    for f in list(files.documentation_pages()):
        text = Path(f.abs_src_path).read_text(encoding="utf-8")
        for name in MARK.findall(text):
            for png, data in _run(name)["pngs"].items():
                uri = f"examples/{png}"
                if files.get_file_from_path(uri) is None:
                    files.append(File.generated(config, uri, content=data))
    return files


def on_page_markdown(markdown, page, config, files):
    def block(m: re.Match) -> str:
        name = m.group(1)
        run = _run(name)
        source = (REPO / "examples" / name).read_text(encoding="utf-8").rstrip()
        figures = "".join(f"\n\n![{png}](examples/{png})" for png in run["pngs"])
        return (f'```python title="examples/{name}"\n{source}\n```\n\n'
                f"Its output, from the build of these pages ({run['s']:.1f} s):\n\n"
                f"```text\n{run['stdout'].rstrip()}\n```{figures}")

    return MARK.sub(block, markdown)


def on_post_build(config):
    """Keep what every example printed and wrote under the site's _examples/NAME/."""
    for name, run in _runs.items():
        out = Path(config["site_dir"]) / "_examples" / name
        out.mkdir(parents=True, exist_ok=True)
        (out / "stdout.txt").write_text(run["stdout"], encoding="utf-8")
        for fname, data in run["files"].items():
            (out / fname).write_bytes(data)
