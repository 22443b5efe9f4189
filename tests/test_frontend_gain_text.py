"""The page holds no copy of what a gain is: every description, as the controllers' gain specification
gives it, is absent from frontend/js/ (the gain editor shows the spec the robot announces)."""

from __future__ import annotations

from pathlib import Path

from controller.controllers import CONTROLLERS
from controller.specs import gain_specs


def _descriptions() -> dict[str, str]:
    out = {}
    for cid in CONTROLLERS:
        for name, spec in gain_specs(cid).items():
            text = " ".join(str(spec.get("description") or "").split())
            if text:
                out[f"{cid}.{name}"] = text
    return out


def _page_text(repo_root: Path) -> dict[str, str]:
    return {p.name: " ".join(p.read_text().split()) for p in sorted((repo_root / "frontend" / "js").glob("*.js"))}


def test_every_controller_describes_its_gains():
    descriptions = _descriptions()
    for cid in CONTROLLERS:
        assert any(k.startswith(f"{cid}.") for k in descriptions), f"{cid} describes none of its gains"
    assert len(descriptions) >= 20, descriptions


def _copied(pages: dict[str, str]) -> dict[str, str]:
    """gain -> the page module holding its description."""
    return {key: name for key, text in _descriptions().items() for name, page in pages.items() if text in page}


def test_no_gain_description_is_copied_into_the_page(repo_root):
    pages = _page_text(repo_root)
    assert "gains.js" in pages and "state.js" in pages, sorted(pages)
    copied = _copied(pages)
    assert copied == {}, f"gain descriptions written into frontend/js (the page must read them from the spec): {copied}"


def test_a_copied_description_is_found_however_it_is_wrapped():
    key, text = next(iter(_descriptions().items()))
    words = text.split()
    source = f'const INFO = {{ g: {{ description: "{" ".join(words[:2])}\n    {" ".join(words[2:])}" }} }};'
    found = _copied({"copy.js": " ".join(source.split())})
    assert found.get(key) == "copy.js", found
