"""The coupling study commands produce their tables from real runs (short settings),
and the small-volume study shows the physics it is about: the lumped node's stable RK4
step scales with V (its eigenvalue is β/V·∂ΣQ/∂p), the singular perturbation's does not."""

from __future__ import annotations

import math

from cosim.cli.main import main
from cosim.machine.inputs import step_input
from cosim.output.results import read_results
from cosim.study.coupling import compare_coupling, small_volume_study


def test_small_volume_stable_step_scales_with_the_volume(tmp_path):
    r = small_volume_study(
        volumes=(1e-5, 1e-6), window=0.04, step_time=0.005, jobs=1, progress=False, output_dir=tmp_path, rel_tol=0.05
    )
    rows = {(x["volume_m3"], x["method"]): x for x in r.rows}
    lumped_big, lumped_small = rows[(1e-5, 0)], rows[(1e-6, 0)]
    ratio = lumped_big["largest_stable_step_s"] / lumped_small["largest_stable_step_s"]
    assert 10 / 1.2 < ratio < 10 * 1.2, ratio
    for v in (1e-5, 1e-6):
        sp = rows[(v, 1)]
        assert sp["largest_stable_step_s"] >= 10 * rows[(v, 0)]["largest_stable_step_s"]
        assert math.isfinite(sp["error_at_stable_step_pct_pump"])
    # the stable step of the lumped node exceeds the C model's conservative bound 2.78/lambda
    assert lumped_small["largest_stable_step_s"] > lumped_small["h_bound_rk4"]
    assert (tmp_path / "table.md").is_file() and (tmp_path / "small_volume.png").is_file()
    assert "claim holds" in r.table


def test_compare_coupling_table_from_real_runs(tmp_path):
    r = compare_coupling(
        steps=(1e-3, 2e-3),
        schemes=("gauss-seidel/extrapolate",),
        duration=0.3,
        inputs=step_input("lift.u", 10.0, 0.05),
        jobs=1,
        progress=False,
        output_dir=tmp_path,
    )
    kinds = {(x["kind"], x["scheme"]) for x in r.rows}
    assert kinds == {("cosim", "gauss-seidel/extrapolate"), ("monolithic", "rk4"), ("monolithic", "trapezoidal")}
    assert all(x["stable"] for x in r.rows)
    by = {(x["kind"], x["scheme"], x["step_s"]): x for x in r.rows}
    # monolithic RK4 is far more accurate than the co-simulation at the same step
    for h in (1e-3, 2e-3):
        assert (
            by[("monolithic", "rk4", h)]["max_pressure_error_Pa"]
            < 0.1 * by[("cosim", "gauss-seidel/extrapolate", h)]["max_pressure_error_Pa"]
        )
    for name in ("table.md", "table.csv", "table.json", "error_vs_step.png"):
        assert (tmp_path / name).is_file()


def test_run_monolithic_writes_the_cosimulation_csv_format(tmp_path, capsys):
    mono, cos = tmp_path / "mono", tmp_path / "cos"
    assert (
        main(["run", "--coupling", "monolithic", "--duration", "0.1", "-o", str(mono), "--no-plots", "--no-progress"])
        == 0
    )
    assert main(["run", "--duration", "0.1", "-o", str(cos), "--no-plots", "--no-progress"]) == 0
    a, b = read_results(mono / "results.csv"), read_results(cos / "results.csv")
    assert list(a) == list(b)
    assert len(a["time"]) == len(b["time"])
    # at rest with zero commands both stay in the same equilibrium start
    assert abs(a["lift.pA"][-1] - b["lift.pA"][-1]) < 1e3
    assert main(["run", "--coupling", "monolithic", "--fmu", "x.fmu", "--duration", "0.1"]) == 2
    assert "uses no FMU" in capsys.readouterr().err
