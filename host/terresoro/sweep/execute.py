"""One run of a sweep, as a Ray task runs it (plain Python: no Ray here, so tests and a
one-worker fallback can call it directly).

The run folder is cleared first: a folder without a finished record is what an interrupted run
left behind, and the session must not append to it (or refuse it as already holding a run).
"""
from __future__ import annotations

import dataclasses
import json
import shutil
import traceback
from pathlib import Path

from terresoro.loop import session

from .record import SUMMARY, make_record, write_record


def run_one(run, folder: str) -> dict:
    """Runs `run` into `folder`; returns its record (written there unless it crashed)."""
    folder = Path(folder)
    try:
        if folder.exists():
            shutil.rmtree(folder)
        folder.mkdir(parents=True)
        kw = dict(run.options_kwargs(), out=str(folder))
        if "force" in {f.name for f in dataclasses.fields(session.Options)}:
            kw["force"] = True          # we cleared it ourselves; never refuse the redo
        try:
            session.run(session.Options(**kw))
        except session.SessionError as exc:
            record = make_record(run, "refused", failure=f"session refused: {exc}")
            write_record(folder, record)
            return record
        # The row is made from summary.json as written (rounded), the same as a resumed row.
        record = make_record(run, "done", summary=json.loads((folder / SUMMARY).read_text()))
        write_record(folder, record)
        return record
    except Exception as exc:      # noqa: BLE001 - any failure of one run is its row, not the sweep's
        last = traceback.extract_tb(exc.__traceback__)[-1:] if exc.__traceback__ else []
        where = f" ({Path(last[0].filename).name}:{last[0].lineno})" if last else ""
        return make_record(run, "crashed", failure=f"crashed: {type(exc).__name__}: {exc}{where}")
