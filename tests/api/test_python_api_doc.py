"""Every ```python block of docs/python-api.md runs, in order, in one namespace."""

import os
import re
from pathlib import Path


ROOT = Path(__file__).resolve().parents[2]
DOC = ROOT / "docs" / "python-api.md"


def test_python_api_page_runs(tmp_path, monkeypatch):
    blocks = re.findall(r"```python\n(.*?)```", DOC.read_text(encoding="utf-8"), flags=re.S)
    assert len(blocks) >= 5
    # the page reads datasets/... relative to the repository root and writes its files in the
    # current folder: run it from a temporary copy-free folder that links the datasets
    (tmp_path / "datasets").symlink_to(ROOT / "datasets")
    monkeypatch.chdir(tmp_path)
    ns: dict = {}
    for i, code in enumerate(blocks):
        try:
            exec(compile(code, f"{DOC.name} block {i + 1}", "exec"), ns)
        except Exception as e:  # noqa: BLE001 - name the failing block
            raise AssertionError(f"{DOC.name} block {i + 1} failed: {e.__class__.__name__}: {e}") from e
    for f in ("arx.h5", "arx.mat", "bode.png"):
        assert os.path.getsize(tmp_path / f) > 0
    assert ns["back"].to_control().input_labels == ["torque"]
