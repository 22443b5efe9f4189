"""Retention: telemetry and events older than ``retention_days`` are deleted once an hour."""

from __future__ import annotations

import asyncio
import logging
import time

from backend.core.storage import Storage

log = logging.getLogger("abhsmc.retention")


async def retention_loop(storage: Storage, retention_days: float, period_s: float = 3600.0) -> None:
    """Prune ``storage`` every ``period_s`` until cancelled (errors are logged, the loop goes on)."""
    while True:
        try:
            cutoff = time.time() - retention_days * 86400.0
            n = await asyncio.to_thread(storage.prune, cutoff)
            if n["telemetry"] or n["events"]:
                log.info("retention: deleted %s", n)
        except Exception as exc:
            log.error("retention pruning failed: %s", exc)
        await asyncio.sleep(period_s)
