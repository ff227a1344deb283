"""The results files: results.csv's text (the compiled formatter writes Python's "%.10g" byte
for byte), results.mat in the Dymola result format read back by scipy (an independent
reader), results.parquet read back by pyarrow, each written block by block and whole after a
divergence or a Ctrl-C, read back by cosim.output.read_results, drawn again by `cosim plot`,
and thinned by --record-every."""

from __future__ import annotations

import json
import os
import signal
import struct
import sys

import numpy as np
import pyarrow.parquet as pq  # the [parquet] extra, in the [test] extra too
import pytest
import scipy.io

import cosim
from cosim.cli.main import main
from cosim.machine.inputs import step_input
from cosim.output import read_results
from cosim.output.formats import MatWriter
from cosim.output.results import _csv_formatter, format_csv_rows, format_csv_rows_python

ALL = "csv,mat,parquet"


def _bits(a):
    return np.ascontiguousarray(a, dtype=np.float64).view(np.uint64)


# --------------------------------------------------------------------------- CSV text
def _hard_values(rng) -> np.ndarray:
    """Values where a shortcut to 10 significant digits goes wrong: exact decimal ties (half
    to even), the neighbours of powers of ten and of 9.9999999995·10^k (the carry into the
    next decade), near-ties below 1e-13 (scaled in two roundings), the edges of the
    fixed/exponent notation (1e-5, 1e10), tiny, huge, subnormal, signed zero, inf and NaN,
    and random values over 60 decades."""
    vals = [0.0, -0.0, np.inf, -np.inf, np.nan, -np.nan, 5e-324, -5e-324, 2.2250738585072014e-308]
    vals += [1.7976931348623157e308, 1234567890.5, 1234567891.5, 12345678905.0, 12345678915.0, -12345678925.0]
    vals += [9.9999999995, 9.9999999995e-5, 0.0001, 1e-5, 9.99999999995e-5, 9999999999.5, 999999999.95, 0.1, 0.3]
    for k in range(-40, 40):
        for d in (1.0, 9.999999999, 9.9999999995, 9.99999999951, 1.0000000005, 5.0, 0.99999999995):
            x = d * 10.0**k
            vals += [x, np.nextafter(x, 0), np.nextafter(x, np.inf), -x]
    ties = rng.integers(10**9, 10**10, 5000).astype(float) + 0.5  # exact: 11 digits ending in 5
    vals += list(ties) + list(ties * 1e-3) + list(ties * 1e3)
    vals += list(ties * 1e-22) + list(ties * 1e-31)  # near-ties where the scaling takes two roundings
    vals += list(rng.standard_normal(20000) * 10.0 ** rng.integers(-30, 30, 20000))
    vals += list(rng.integers(-(10**12), 10**12, 5000).astype(float))
    v = np.array(vals)
    return v[: (v.size // 20) * 20].reshape(-1, 20)


def test_the_compiled_csv_text_is_pythons_text_byte_for_byte():
    assert _csv_formatter() is not None  # built with the system compiler, as the FMUs are
    block = _hard_values(np.random.default_rng(7))
    assert format_csv_rows(block) == format_csv_rows_python(block)
    # and the reference is np.savetxt's "%.10g" text
    import io

    buf = io.BytesIO()
    np.savetxt(buf, block[:50], fmt="%.10g", delimiter=",")
    assert format_csv_rows_python(block[:50]) == buf.getvalue()


# --------------------------------------------------------------------------- one run, all formats
@pytest.fixture(scope="module")
def run_all(jib_fmu, tmp_path_factory):
    out = tmp_path_factory.mktemp("formats") / "run"
    r = cosim.run_cosim(
        fmu=jib_fmu,
        inputs=step_input("lift.u", 10.0, 0.1),
        duration=0.4,
        output_dir=out,
        plots=False,
        progress=False,
        formats=ALL,
    )
    return r, out


def test_the_csv_formatter_is_ready_when_the_writer_opens(tmp_path, monkeypatch):
    """Its first build (a compiler run, on a user's first run) belongs to the run's set-up, not
    to its timed loop, whose wall time the summary reports: the writer loads it when it opens,
    before the first block."""
    from cosim.output import results

    monkeypatch.setattr(results, "_CSV_C", None)  # not yet loaded in this process
    writer = results.ResultsWriter(tmp_path / "results.csv", ["a", "b"])
    try:
        assert results._CSV_C is not None  # the formatter, or False where no compiler builds it
    finally:
        writer.close()


def test_a_runs_csv_is_the_text_the_old_writer_wrote(run_all):
    r, out = run_all
    assert r.summary["rows_in_memory"] == r.summary["rows_recorded"] == r.data.shape[0]  # every row in memory
    header = (",".join(f'"{c}"' for c in r.columns) + "\n").encode()
    assert (out / "results.csv").read_bytes() == header + format_csv_rows_python(r.data)


def test_the_mat_file_is_a_dymola_result_file_that_scipy_reads(run_all):
    r, out = run_all
    m = scipy.io.loadmat(out / "results.mat", chars_as_strings=False)
    assert ["".join(row).rstrip() for row in m["Aclass"]] == ["Atrajectory", "1.1", "", "binTrans"]
    names = ["".join(col).rstrip() for col in m["name"].T]  # binTrans: one name per column
    descriptions = ["".join(col).rstrip() for col in m["description"].T]
    assert names == r.columns
    by_name = dict(zip(names, descriptions))
    assert by_name["time"].endswith("[s]") and by_name["lift.pA"].endswith("[Pa]")
    assert by_name["lift_joint"].endswith("[rad]") and by_name["lift.force"].endswith("[N]")
    assert by_name["lift.u"].endswith("[V]")
    info = m["dataInfo"]  # 4 × n: data matrix, column, interpolation, extrapolation
    assert info.shape == (4, len(names)) and list(info[:, 0]) == [0, 1, 0, -1]
    assert list(info[0, 1:]) == [2] * (len(names) - 1) and list(info[1]) == list(range(1, len(names) + 1))
    data = m["data_2"].T  # binTrans: one column per time
    assert data.shape == r.data.shape and np.array_equal(_bits(data), _bits(r.data))
    assert m["data_1"].ravel().tolist() == [r.data[0, 0], r.data[-1, 0]]


def test_the_parquet_file_holds_the_runs_values_bit_for_bit_with_units(run_all):
    r, out = run_all
    table = pq.read_table(out / "results.parquet")
    assert table.column_names == r.columns
    for j, name in enumerate(r.columns):
        assert np.array_equal(_bits(table.column(name).to_numpy()), _bits(r.data[:, j]))
    meta = table.schema.field("lift.pA").metadata
    assert meta[b"unit"] == b"Pa" and b"pressure" in meta[b"description"]
    assert table.schema.field("tilt.strokeRate").metadata[b"unit"] == b"m/s"


def test_read_results_reads_every_format_with_its_units(run_all):
    r, out = run_all
    csv_, mat, par = (read_results(out / f"results.{s}") for s in ("csv", "mat", "parquet"))
    folder = read_results(out)
    assert folder.path.name == "results.mat"  # a folder: its exact format first
    for got in (csv_, mat, par):
        assert list(got) == r.columns
        assert got.units["lift.pA"] == "Pa" and got.units["time"] == "s"  # the CSV's from summary.json
    for name in r.columns:
        assert np.array_equal(_bits(mat[name]), _bits(par[name]))
        # the CSV holds 10 significant digits
        np.testing.assert_allclose(csv_[name], mat[name], rtol=5e-10, atol=0)
    assert "chamber pressure" in mat.descriptions["lift.pA"]
    assert json.loads((out / "summary.json").read_text())["units"]["lift.force"] == "N"
    assert set(r.files) >= {"results", "results_mat", "results_parquet", "summary"}


# --------------------------------------------------------------------------- block by block
def test_the_mat_file_reads_whole_after_every_block_and_after_a_cut_write(tmp_path):
    path = tmp_path / "results.mat"
    rng = np.random.default_rng(3)
    blocks = [np.column_stack([np.arange(k, k + n) * 0.1, rng.standard_normal((n, 2))]) for k, n in ((0, 4), (4, 3))]
    w = MatWriter(path, ["time", "a", "b"], {"a": ("Pa", "a pressure")})
    for i, b in enumerate(blocks):
        w.write_block(b)
        m = scipy.io.loadmat(path)
        want = np.vstack(blocks[: i + 1])
        assert np.array_equal(m["data_2"].T, want) and m["data_1"].ravel().tolist() == [0.0, want[-1, 0]]
    with open(path, "ab") as f:  # a write cut half-way through a row (a process stopped mid-block)
        f.write(struct.pack("<2d", 1.0, 2.0))
    w.close()
    m = scipy.io.loadmat(path)
    assert np.array_equal(m["data_2"].T, np.vstack(blocks))


def _pyarrow_missing(monkeypatch):
    for name in [m for m in sys.modules if m == "pyarrow" or m.startswith("pyarrow.")]:
        monkeypatch.delitem(sys.modules, name)
    monkeypatch.setitem(sys.modules, "pyarrow", None)  # import pyarrow raises ImportError


def test_parquet_without_pyarrow_is_refused_naming_the_extra(jib_fmu, tmp_path, monkeypatch, capsys):
    _pyarrow_missing(monkeypatch)
    out = tmp_path / "o"
    code = main(["run", "--fmu", str(jib_fmu), "--duration", "0.1", "--format", "csv,parquet", "-o", str(out)])
    err = capsys.readouterr().err
    assert code == 2 and "hydrocosim[parquet]" in err and "Traceback" not in err, err
    assert not out.exists()


@pytest.mark.parametrize("spec, message", [("xls", "unknown result format"), (",", "no result format given")])
def test_a_bad_format_is_refused_with_the_allowed_ones(jib_fmu, tmp_path, capsys, spec, message):
    code = main(["run", "--fmu", str(jib_fmu), "--duration", "0.1", "--format", spec, "-o", str(tmp_path / "o")])
    err = capsys.readouterr().err
    assert code == 2 and message in err and "csv, mat, parquet" in err, err
    assert not (tmp_path / "o").exists()


def _same_rows_in_every_format(out) -> np.ndarray:
    csv_ = read_results(out / "results.csv")
    mat, par = read_results(out / "results.mat"), read_results(out / "results.parquet")
    for name in csv_:
        assert np.array_equal(_bits(mat[name]), _bits(par[name]))
        np.testing.assert_allclose(csv_[name], mat[name], rtol=5e-10, atol=0)
    return mat["time"]


def test_a_divergence_leaves_every_format_readable_up_to_the_last_good_step(jib_fmu, tmp_path):
    from cosim.multibody import load_model
    from hydrocosim_models import model_path

    model = load_model(model_path("jib_crane"))
    relief = model.extra["cosim"]["limits"]
    model.extra["cosim"]["limits"]["pressure_margin"] = 68e5 - _relief(relief, jib_fmu)  # limit 68 bar
    r = cosim.run_cosim(
        model,
        fmu=jib_fmu,
        inputs=step_input("lift.u", 10.0, 0.2),
        duration=2.0,
        progress=False,
        output_dir=tmp_path / "o",
        plots=False,
        formats=ALL,
    )
    assert isinstance(r.error, cosim.DivergenceError) and r.error.variable == "lift.pA"
    t = _same_rows_in_every_format(tmp_path / "o")
    assert t[-1] == pytest.approx(r.error.time - 1e-3)  # the last good step, and no later row
    assert read_results(tmp_path / "o" / "results.mat")["lift.pA"].max() <= 68e5


def _relief(limits, fmu) -> float:
    from fmpy import read_model_description

    name = limits["relief_pressure"]
    if not isinstance(name, str):
        return float(name)
    v = next(v for v in read_model_description(str(fmu)).modelVariables if v.name == name)
    return float(v.start)


def test_ctrl_c_during_the_run_leaves_every_format_readable(jib_fmu, tmp_path, monkeypatch):
    from cosim.output.progress import Progress

    real = Progress.update
    sent = []

    def update(self, done, extra="", force=False):
        if done >= 1.0 and not sent:  # after the first block of rows: Ctrl-C, as a user would
            sent.append(done)
            os.kill(os.getpid(), signal.SIGINT)
        return real(self, done, extra, force)

    monkeypatch.setattr(Progress, "update", update)
    with pytest.raises(cosim.RunInterrupted) as stop:
        cosim.run_cosim(fmu=jib_fmu, duration=3.0, output_dir=tmp_path / "o", plots=False, progress=True, formats=ALL)
    t = _same_rows_in_every_format(tmp_path / "o")
    summary = json.loads((tmp_path / "o" / "summary.json").read_text())
    assert "interrupted" in summary["stopped"] and 1.0 <= t[-1] < 3.0
    assert t[-1] == pytest.approx(summary["simulated_time_s"]) == pytest.approx(stop.value.result.time[-1])


def test_record_every_thins_every_format(jib_fmu, tmp_path):
    r = cosim.run_cosim(
        fmu=jib_fmu, duration=0.35, output_dir=tmp_path / "o", plots=False, progress=False, record_every=10, formats=ALL
    )
    t = _same_rows_in_every_format(tmp_path / "o")
    # steps 0, 10, …, 350: every 10th macro step and the last
    np.testing.assert_allclose(t, np.arange(0, 351, 10) * 1e-3, rtol=0, atol=1e-12)
    assert r.summary["rows_recorded"] == t.size


# --------------------------------------------------------------------------- cosim plot
@pytest.mark.parametrize("which", ["results.mat", "results.parquet", "results.csv", "."])
def test_cosim_plot_draws_the_standard_plots_from_any_format(run_all, tmp_path, capsys, which):
    _, out = run_all
    target = tmp_path / which.replace(".", "_")
    assert main(["plot", str(out / which), "-o", str(target)]) == 0
    for png in ("time_series.png", "machine.png"):
        assert (target / png).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert sorted(p.name for p in target.iterdir()) == ["machine.png", "time_series.png"]


def test_cosim_plot_of_a_folder_without_results_is_refused(tmp_path, capsys):
    assert main(["plot", str(tmp_path)]) == 2
    assert "holds no results file" in capsys.readouterr().err


def test_the_plots_start_after_the_results_and_the_summary_are_closed(jib_fmu, tmp_path, monkeypatch):
    """The plotter of a run sees every results file whole (the Parquet footer written: its
    writer closed) and summary.json written, before it draws anything."""
    import cosim.api

    seen = {}

    def run_plots(result, model, binding):
        def plot(work):
            seen.update({f: read_results(work / f"results.{f}") for f in ("csv", "mat", "parquet")})
            seen["summary"] = json.loads((work / "summary.json").read_text())
            return {}

        return plot

    monkeypatch.setattr(cosim.api, "run_plots", run_plots)
    r = cosim.run_cosim(fmu=jib_fmu, duration=0.2, output_dir=tmp_path / "o", progress=False, formats=ALL)
    for f in ("csv", "mat", "parquet"):
        assert seen[f]["time"].size == r.data.shape[0] and seen[f]["time"][-1] == pytest.approx(0.2)
    assert seen["summary"]["simulated_time_s"] == pytest.approx(0.2) and seen["summary"]["stopped"] is None


def test_the_monolithic_coupling_writes_the_chosen_formats(tmp_path):
    from cosim.stepping.monolithic import run_monolithic

    r = run_monolithic(duration=0.05, output_dir=tmp_path / "o", plots=False, progress=False, formats="mat")
    assert sorted(p.name for p in (tmp_path / "o").iterdir()) == ["results.mat", "summary.json"]
    m = scipy.io.loadmat(tmp_path / "o" / "results.mat", chars_as_strings=False)
    assert ["".join(c).rstrip() for c in m["name"].T] == r.columns
    assert np.array_equal(_bits(m["data_2"].T), _bits(r.data))
    assert r.files["results"] == r.files["results_mat"] == tmp_path / "o" / "results.mat"
