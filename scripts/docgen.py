"""Refresh the generated blocks of ``docs/paper-reproduction.md`` from a study run.

The document keeps hand-written analysis around blocks delimited by
``<!-- BEGIN GENERATED: name -->`` / ``<!-- END GENERATED: name -->``; this tool replaces the blocks'
contents with the files written by ``abhsmc paper`` (``comparison.md``, ``metrics.md``) and
``abhsmc montecarlo --out`` (``montecarlo.json``), so the numbers in the document are always those of
an actual run::

    .venv/bin/python scripts/docgen.py --paper out/paper --montecarlo montecarlo=out/mc \
        --montecarlo montecarlo_literal=out/mc_literal docs/paper-reproduction.md

(each ``--montecarlo BLOCK=DIR`` fills the block ``BLOCK``; a bare ``DIR`` fills ``montecarlo``).
"""

from __future__ import annotations

import argparse
import json
import re
import sys
from pathlib import Path


def replace_block(text: str, name: str, content: str) -> str:
    """Replace the body of the generated block ``name`` (which must exist exactly once)."""
    pat = re.compile(rf"(<!-- BEGIN GENERATED: {re.escape(name)} -->\n)(.*?)(<!-- END GENERATED: {re.escape(name)} -->)",
                     re.S)
    if len(pat.findall(text)) != 1:
        raise ValueError(f"the document needs exactly one generated block {name!r}")
    return pat.sub(lambda m: m.group(1) + content.rstrip("\n") + "\n" + m.group(3), text)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--paper", type=Path, required=True, help="output directory of `abhsmc paper`")
    ap.add_argument("--montecarlo", action="append", default=[],
                    help="BLOCK=DIR: output directory of `abhsmc montecarlo` for generated block BLOCK")
    ap.add_argument("doc", type=Path)
    args = ap.parse_args(argv)
    text = args.doc.read_text(encoding="utf-8")
    text = replace_block(text, "comparison", (args.paper / "comparison.md").read_text(encoding="utf-8"))
    metrics = (args.paper / "metrics.md").read_text(encoding="utf-8")
    metrics = metrics.replace("# Paper study metrics\n\n", "", 1).replace("### ", "#### ")
    text = replace_block(text, "metrics", metrics)
    for item in args.montecarlo:
        from study.montecarlo import summary_table

        block, _, d = item.rpartition("=")
        doc = json.loads((Path(d) / "montecarlo.json").read_text(encoding="utf-8"))
        st = doc["settings"]
        head = (f"`abhsmc montecarlo --runs {st['runs']} --seed {st['seed']} --trajectory {st['trajectory']} "
                f"--mode {st['mode']} --variant {st['variant']}`: {st['runs']} samples × 3 controllers, "
                f"{st['duration_s']:g} s each; {doc['wall_s']:.1f} s wall.\n\n")
        body = head + summary_table(doc["summary"])
        if doc.get("paired"):
            from study.stats import paired_table

            body += ("\n\npaired differences A − B on the same draws (mean [95 % interval]; Δ success is the "
                     "difference of the success rates):\n\n" + paired_table(doc["paired"]))
        text = replace_block(text, block or "montecarlo", body)
    args.doc.write_text(text, encoding="utf-8")
    print(f"updated {args.doc}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
