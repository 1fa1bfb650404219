"""A picture of the results page (the README's): the main job's report, as headless Chromium shows it.

    python benchmarks/report_picture.py            # writes docs/figures/report.png

Runs ``crobot-eval --seeds 3`` (the main job's rows on the paper scenario, three seeds) into a
temporary folder and takes a 1280 x 1000 screenshot of its ``report.html`` with Debian's
``chromium`` (``apt-get install chromium``).
"""

from __future__ import annotations

import argparse
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--out", default=str(ROOT / "docs" / "figures" / "report.png"))
    args = p.parse_args(argv)
    browser = shutil.which("chromium") or shutil.which("chromium-browser")
    if not browser:
        print("report_picture: needs Debian's chromium (apt-get install chromium)", file=sys.stderr)
        return 2
    from crobot_gym.cli import main as eval_main

    with tempfile.TemporaryDirectory() as d:
        out = Path(d) / "paper"
        if eval_main(["--seeds", "3", "--no-progress", "--out", str(out)]) != 0:
            return 1
        shot = Path(args.out).resolve()
        subprocess.run([browser, "--headless=new", "--no-sandbox", "--disable-gpu", "--hide-scrollbars", "--window-size=1280,1000",
                        f"--screenshot={shot}", (out / "report.html").as_uri()], check=True, capture_output=True, timeout=120)  # fmt: skip
    print(f"wrote {shot}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
