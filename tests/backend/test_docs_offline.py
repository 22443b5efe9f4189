"""``/docs`` and ``/redoc`` render with no internet: every script, style and icon they load is served by
the app itself from the installed ``fastapi_offline`` package."""

from __future__ import annotations

import re
from pathlib import Path

from fastapi.testclient import TestClient

from backend.app import create_app
from backend.core.factory import docs_static_dir
from backend.core.settings import Settings


def _asset_urls(html: str) -> list[str]:
    return re.findall(r'(?:src|href)=["\']([^"\']+)["\']', html)


def test_docs_and_redoc_assets_are_local(tmp_path):
    settings = Settings(data_dir=tmp_path, zenoh_enabled=False, ingest_token="i", control_token="c",
                        retention_days=0)
    with TestClient(create_app(settings), base_url="http://localhost") as client:
        for page, expected in (("/docs", {"swagger-ui-bundle.js", "swagger-ui.css", "favicon.png"}),
                               ("/redoc", {"redoc.standalone.js", "favicon.png"})):
            r = client.get(page)
            assert r.status_code == 200, page
            html = r.text
            assert r.headers["content-security-policy"].startswith("default-src 'self'"), page
            assert "cdn.jsdelivr" not in html and "fonts.googleapis" not in html, page
            urls = _asset_urls(html)
            assert {Path(u).name for u in urls} >= expected, (page, urls)
            for url in urls:
                assert url.startswith("/"), (page, url)  # same origin, never another host
                asset = client.get(url)
                assert asset.status_code == 200 and len(asset.content) > 0, (page, url)
            # the asset bytes are the installed package's files
            js = next(u for u in urls if u.endswith(".js"))
            assert client.get(js).content == (docs_static_dir() / Path(js).name).read_bytes()
        assert client.get("/openapi.json").json()["info"]["title"] == "ABHSMC telemetry service"
