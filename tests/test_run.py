"""`robomill run` end to end on the stairway sample, at coarse settings (the default tier);
the full-resolution run of every sample is CI's job (.ci/run) and the slow tier's."""

import json
from pathlib import Path

import pytest
from click.testing import CliRunner

from robomill.krl.reader import read_krl_folder
from robomill_cli.main import main
from robomill_cli.run import program_name

SAMPLES = Path(__file__).resolve().parent.parent / "samples" / "apt"


def test_program_name():
    assert program_name("a/stairway.apt") == "STAIRWAY"
    assert program_name("solidworks-Interface-glue.apt") == "SOLIDWORKS_INTERFACE"
    assert program_name("3d.apt") == "J3D"


def coarse(out):
    return ["run", str(SAMPLES / "stairway.apt"), "-o", str(out), "--starts", "1",
            "--voxel", "0.4", "--steps-per-rev", "36", "--iterations", "1", "--allow-chatter",
            "--json"]


@pytest.fixture(scope="module")
def stairway_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("run")
    r = CliRunner().invoke(main, coarse(out))
    return out, r


def test_run_writes_every_artefact_and_a_summary(stairway_run):
    out, r = stairway_run
    assert r.exit_code == 0, r.output
    names = {p.name for p in out.iterdir()}
    for n in ("placement.json", "placement.png", "design.json", "lobes.png", "simulation.npz",
              "simulation.json", "compensation.npz", "STAIRWAY.src", "STAIRWAY.dat",
              "validation.json", "run.json", "report.html"):
        assert n in names, n
    summary = json.loads(r.stdout)
    assert summary.pop("report") == "report.html"
    assert summary == json.loads((out / "run.json").read_text())
    assert summary["program_files"] == ["STAIRWAY.dat", "STAIRWAY.src"]
    assert summary["placement"]["mean_deflection_mm"] <= summary["placement"]["default_mean_deflection_mm"]
    # the two slots, each re-simulated with its compensation: the RMS error must fall
    cuts = summary["validation"]["cuts"]
    assert [c["first_line"] for c in cuts] == [26, 36]
    for c in cuts:
        assert c["compensated_rms_mm"] < 0.5 * c["uncompensated_rms_mm"]
    prog = read_krl_folder(out / "STAIRWAY.src")
    assert len(prog.poses) > 900  # two 145 mm slots every 0.3 mm, plus the approach


@pytest.mark.slow
def test_run_is_deterministic(stairway_run, tmp_path):
    out, _ = stairway_run
    r = CliRunner().invoke(main, coarse(tmp_path))
    assert r.exit_code == 0, r.output
    for n in ("placement.json", "design.json", "simulation.npz", "compensation.npz",
              "STAIRWAY.src", "STAIRWAY.dat"):
        assert (out / n).read_bytes() == (tmp_path / n).read_bytes(), n


def test_run_stops_with_the_failing_stage_code(tmp_path):
    bad = tmp_path / "bad.apt"
    bad.write_text("UNITS/MM\nGOTO/1,2\nFINI\n")
    r = CliRunner().invoke(main, ["run", str(bad), "-o", str(tmp_path / "out")])
    assert r.exit_code == 2 and "bad.apt:2:" in r.output
    assert not (tmp_path / "out" / "placement.json").exists()


def test_run_refuses_a_part_that_cannot_fit_before_any_stage_output(tmp_path):
    """Issue 15's case: a 2.1 m x 0.9 m plate (its contour's own bounding box as the stock)
    in the default cell: place refuses it (exit 1, the reason) before the forces; nothing
    is written."""
    job = tmp_path / "plate.apt"
    job.write_text("\n".join([
        "UNITS/MM", "$$ robomill stock box -20,-20,0,2120,920,12", "CUTTER/40,1,0,0,0,0,50",
        "SPINDL/RPM,3000,CLW", "FROM/0,0,40", "FEDRAT/MMPM,600", "GOTO/0,0,6",
        "GOTO/2100,0,6", "GOTO/2100,900,6", "GOTO/0,900,6", "GOTO/0,0,6", "FINI"]) + "\n")
    out = tmp_path / "out"
    r = CliRunner().invoke(main, ["run", str(job), "-o", str(out), "--allow-chatter"])
    assert r.exit_code == 1, r.output
    assert "cannot be placed" in r.output and "2140.0 x 940.0 mm footprint" in r.output
    assert not any(out.iterdir()) if out.exists() else True


def test_worse_cuts_are_the_cuts_the_compensation_makes_worse():
    from robomill.simulate.validation import CutError, Trial, WORSE_MARGIN_MM, worse_cuts
    ce = lambda line, m: CutError(line, line + 4, 10.0, m, m, m, m, m, m)  # noqa: E731
    t = Trial(-1, (1, 1), (1,) * 6, (ce(10, 0.20), ce(20, 0.10), ce(30, 0.10)),
              (ce(10, 0.05), ce(20, 0.10 + 0.9 * WORSE_MARGIN_MM), ce(30, 0.13)))
    (f,) = worse_cuts(t)  # cut 2 within the margin is not worse; cut 3 is
    assert f.kind == "compensation-worse" and f.line == 30
    assert f.message == ("cut 3 (lines 30-34): max error 0.1300 mm with compensation, "
                         "0.1000 mm without (nominal validation)")
    assert [g.line for g in worse_cuts(t, margin_mm=0.0)] == [20, 30]


def test_run_writes_no_program_where_compensation_is_worse(tmp_path, monkeypatch):
    """The rule's wiring: with the margin below any difference every cut counts as worse
    (the coarse stairway's compensated errors are smaller, so the margin is made negative
    by more than the uncompensated errors): exit 1, validation.json with the findings, no
    program; --allow-worse writes it with a warning."""
    import robomill.simulate.validation as V
    monkeypatch.setattr(V, "WORSE_MARGIN_MM", -10.0)
    r = CliRunner().invoke(main, coarse(tmp_path / "a")[:-1] + ["--no-report"])
    assert r.exit_code == 1, r.output
    assert "the compensation machines 2 cut(s) worse than no compensation" in r.output
    assert "line 26: [compensation-worse] cut 1 (lines 26-" in r.output
    names = {p.name for p in (tmp_path / "a").iterdir()}
    assert "validation.json" in names and "compensation.npz" in names
    assert not any(n.endswith((".src", ".dat")) for n in names) and "run.json" not in names
    v = json.loads((tmp_path / "a" / "validation.json").read_text())
    assert [f["line"] for f in v["nominal"]["findings"]] == [26, 36]
    r = CliRunner().invoke(main, coarse(tmp_path / "b") + ["--no-report", "--allow-worse"])
    assert r.exit_code == 0, r.output
    summary = json.loads(r.stdout)
    assert summary["program_files"] == ["STAIRWAY.dat", "STAIRWAY.src"]
    assert [f["line"] for f in summary["validation"]["findings"]] == [26, 36]
