"""`flexid import` and `flexid simulate` write long signals chunked and compressed (issue 21.2),
so that the streamed pipelines (flexid.identify.streaming) read them in chunks."""

from __future__ import annotations

import h5py
import numpy as np
import pytest
from typer.testing import CliRunner

from cli.main import app
from flexid.data.io import SIGNAL_CHUNK

runner = CliRunner()


def _layout(path):
    out = {}
    with h5py.File(path, "r") as f:
        def visit(name, obj):
            if isinstance(obj, h5py.Dataset) and name.startswith("experiments/") and obj.ndim == 1 \
                    and "/segments/" not in name:
                out[name] = (obj.shape[0], obj.chunks, obj.compression, obj.shuffle)
        f.visititems(visit)
    return out


def test_import_writes_long_signals_chunked_and_compressed(tmp_path):
    n = 20_000
    rng = np.random.default_rng(0)
    u = rng.standard_normal(n) + 0.2                    # a torque with an offset [N m]
    y = np.round(np.cumsum(u) * 1e-3 / 1e-4) * 1e-4     # an encoder angle, quantised [deg]
    csv = tmp_path / "run.csv"
    csv.write_text("t,u,y\n" + "".join(f"{i / 1000:.3f},{a:.6f},{b:.4f}\n" for i, (a, b) in enumerate(zip(u, y))))
    out = tmp_path / "run.h5"
    r = runner.invoke(app, ["import", str(csv), "-o", str(out), "--map", "u=torque:N*m", "--map", "y=theta:deg",
                            "--time-column", "t", "--kind", "random"])
    assert r.exit_code == 0, r.output
    lay = _layout(out)
    assert lay, lay
    for name, (size, chunks, comp, shuffle) in lay.items():
        assert size == n and chunks == (SIGNAL_CHUNK if size > SIGNAL_CHUNK else size,) and comp == "gzip" \
            and shuffle, (name, chunks, comp)


@pytest.mark.slow  # the simulator takes 5-15 s on the shared cores; the writer it calls is tested below
def test_simulate_writes_long_signals_chunked_and_short_ones_contiguous(tmp_path):
    out = tmp_path / "sim.h5"
    r = runner.invoke(app, ["simulate", "one-link-beam", "-e", "random", "--duration", "5", "--fs", "1000", "-o",
                            str(out)])
    assert r.exit_code == 0, r.output
    lay = _layout(out)
    assert lay
    for name, (size, chunks, comp, shuffle) in lay.items():
        assert size == 5000 and chunks == (5000,) and comp == "gzip" and shuffle, (name, size, chunks, comp)
    short = tmp_path / "short.h5"
    assert runner.invoke(app, ["simulate", "one-link-beam", "-e", "random", "--duration", "2", "-o",
                               str(short)]).exit_code == 0
    assert all(c is None and comp is None for _, c, comp, _ in _layout(short).values())


def test_writer_chunks_a_long_signal_in_signal_chunk_pieces(tmp_path):
    from flexid.data import Experiment, Recording, Signal, write

    n = 3 * SIGNAL_CHUNK + 17
    rng = np.random.default_rng(1)
    u = np.round(rng.standard_normal(n) * 100) / 100
    e = Experiment("run", "random", [Signal("torque", u, "N*m"), Signal("theta", 0.5 * u + 0.01, "deg")], 1000.0)
    write(Recording([e], source="recorded"), tmp_path / "r.h5")
    for _, (size, chunks, comp, shuffle) in _layout(tmp_path / "r.h5").items():
        assert size == n and chunks == (SIGNAL_CHUNK,) and comp == "gzip" and shuffle
    with h5py.File(tmp_path / "r.h5", "r") as f:
        np.testing.assert_array_equal(f["experiments/run/torque"][()], u)   # lossless
