"""Write the gain table of ``docs/controllers.md`` from the gain specification (or check it is current).

The table is generated from the gains models (:func:`controller.specs.gain_table_markdown`, i.e. their
``model_json_schema()``): the block between ``<!-- BEGIN GENERATED: gains -->`` and
``<!-- END GENERATED: gains -->`` is replaced::

    PYTHONPATH=$PWD .venv/bin/python scripts/gaintable.py docs/controllers.md           # rewrite
    PYTHONPATH=$PWD .venv/bin/python scripts/gaintable.py --check docs/controllers.md   # exit 1 if stale
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

from docgen import replace_block  # noqa: E402

BLOCK = "gains"


def render(text: str) -> str:
    """``text`` (the document) with its generated gain table replaced by the current one."""
    from controller.specs import gain_table_markdown

    return replace_block(text, BLOCK, gain_table_markdown())


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--check", action="store_true", help="only check that the committed table is current")
    ap.add_argument("doc", type=Path, nargs="?", default=Path("docs/controllers.md"))
    args = ap.parse_args(argv)
    try:
        text = args.doc.read_text(encoding="utf-8")
        new = render(text)
    except (OSError, ValueError) as exc:
        print(f"{args.doc}: {exc}", file=sys.stderr)
        return 2
    if args.check:
        if new != text:
            print(f"{args.doc}: the gain table is stale; run scripts/gaintable.py {args.doc}", file=sys.stderr)
            return 1
        print(f"{args.doc}: the gain table is current")
        return 0
    args.doc.write_text(new, encoding="utf-8")
    print(f"updated {args.doc}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
