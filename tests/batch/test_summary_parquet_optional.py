"""pyarrow is optional (issue 18): the batch summary is always CSV, Parquet only when
pyarrow imports."""

from __future__ import annotations

import pandas as pd
import pytest

from flexid.batch import runner
from flexid.batch.runner import BatchSummary, TaskRecord, _write_summary


def _summary(tmp_path):
    recs = [TaskRecord("a/arx", "job", "a.h5", "0" * 64, "arx", "r1", "ok", seconds=0.5, metrics={"fit": 91.0}),
            TaskRecord("b/arx", "job", "b.h5", "1" * 64, "arx", "r1", "failed", error="no signal 'theta'")]
    return BatchSummary("job", recs, tmp_path)


def test_summary_without_pyarrow_is_csv_only(tmp_path, monkeypatch):
    (tmp_path / "summary.parquet").write_bytes(b"stale")  # from an earlier run with pyarrow
    monkeypatch.setattr(runner, "_have_pyarrow", lambda: False)  # as without the extra
    s = _summary(tmp_path)
    _write_summary(s, tmp_path)
    assert s.summary_parquet is None and not (tmp_path / "summary.parquet").exists()
    df = pd.read_csv(s.summary_csv)
    assert list(df["status"]) == ["ok", "failed"] and df.loc[1, "error"] == "no signal 'theta'"
    assert s.to_dict()["summary_parquet"] is None


def test_summary_with_pyarrow_has_parquet_too(tmp_path):
    pytest.importorskip("pyarrow")
    assert runner._have_pyarrow()
    s = _summary(tmp_path)
    _write_summary(s, tmp_path)
    df = pd.read_parquet(s.summary_parquet)
    assert list(df["status"]) == ["ok", "failed"] and df.loc[0, "fit"] == 91.0
