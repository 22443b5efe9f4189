"""PNG snapshots of the study's HTML figures, rendered by a real headless Chromium (playwright).

plotly's own PNG export needs kaleido, which is not installed; a browser screenshot of the very HTML
file the user opens shows exactly what the interactive figure shows.  Used to refresh the images in
``docs/paper-reproduction/``::

    .venv/bin/python scripts/snapshots.py out/paper docs/paper-reproduction

Needs ``playwright`` (dev dependency) and a Chromium at ``/usr/bin/chromium``.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

#: (figure file, drop-down entry to select, PNG name)
SNAPSHOTS = (
    ("fig08_line_nominal.html", "paper mode, literal law", "fig08_line_nominal_literal.png"),
    ("fig08_line_nominal.html", "paper mode, corrected law", "fig08_line_nominal_corrected.png"),
    ("fig09_sine_nominal.html", "paper mode, corrected law", "fig09_sine_nominal_corrected.png"),
    ("fig13-14_sine_mass25_disturbance.html", "paper mode, corrected law",
     "fig13-14_sine_mass25_disturbance_corrected.png"),
    ("fig11-12_line_mass15_disturbance.html", "realistic mode, corrected law",
     "fig11-12_line_mass15_disturbance_realistic_corrected.png"),
    ("rbf_sine_mass25_disturbance.html", "paper mode, corrected law", "rbf_sine_mass25_disturbance_corrected.png"),
    ("fig10_disturbance.html", None, "fig10_disturbance.png"),  # no drop-down: one signal
)

SELECT_JS = """(label) => {
  const gd = document.querySelector('.plotly-graph-div');
  const buttons = gd.layout.updatemenus[0].buttons;
  const i = buttons.findIndex(b => b.label === label);
  if (i < 0) return false;
  Plotly.restyle(gd, buttons[i].args[0]);
  Plotly.relayout(gd, {'updatemenus[0].active': i});
  return true;
}"""


def render(fig_dir: Path, out_dir: Path, chromium: str = "/usr/bin/chromium") -> list[Path]:
    """Render :data:`SNAPSHOTS` from ``fig_dir`` into ``out_dir``; returns the PNG paths."""
    from playwright.sync_api import sync_playwright

    out_dir.mkdir(parents=True, exist_ok=True)
    written = []
    with sync_playwright() as p:
        browser = p.chromium.launch(executable_path=chromium, args=["--no-sandbox"])
        try:
            page = browser.new_page(viewport={"width": 1400, "height": 800})
            for html, label, png in SNAPSHOTS:
                page.goto((fig_dir / html).resolve().as_uri())
                page.wait_for_selector(".plotly-graph-div .main-svg")
                if label is not None and not page.evaluate(SELECT_JS, label):
                    raise RuntimeError(f"{html}: no drop-down entry {label!r}")
                page.wait_for_timeout(300)
                page.screenshot(path=str(out_dir / png))
                written.append(out_dir / png)
        finally:
            browser.close()
    return written


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("study_dir", type=Path, help="output directory of `abhsmc paper`")
    ap.add_argument("out_dir", type=Path)
    args = ap.parse_args(argv)
    for p in render(args.study_dir / "figures", args.out_dir):
        print(p)
    return 0


if __name__ == "__main__":
    sys.exit(main())
