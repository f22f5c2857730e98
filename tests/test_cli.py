"""Command line: simulate, pole, errors (one line, no traceback, nothing written), help."""
import json
import subprocess
import sys
from pathlib import Path

import pytest

import vaultopt
from vaultopt.cli import main

ROOT = Path(__file__).resolve().parents[1]
REF = ROOT / "problems" / "reijne2016.toml"
REQUIRED = ("time_s,x1_m,y1_m,phi_rad,theta_rad,vx1_mps,vy1_mps,dphi_radps,dtheta_radps,M1_Nm,"
            "M2_Nm,chord_m,Rn_N,Rt_N,Fx_N,Fy_N,com_x_m,com_y_m,com_vx_mps,com_vy_mps,beta_rad,"
            "E_kin_J,E_pot_J,E_pole_J,W1_J,W2_J").split(",")


def run(*args):
    return subprocess.run([sys.executable, "-m", "vaultopt", *map(str, args)],
                          capture_output=True, text=True, cwd=ROOT)


def test_simulate_writes_trajectory_and_summary(tmp_path, capsys):
    out = tmp_path / "sim"
    assert main(["simulate", str(REF), "--out", str(out)]) == 0
    printed = capsys.readouterr().out
    assert "outcome: valid" in printed and "peak CoM height" in printed
    head = (out / "trajectory.csv").read_text().splitlines()
    cols = head[0].split(",")
    for c in REQUIRED:
        assert c in cols, c
    s = json.loads((out / "summary.json").read_text())
    for k in ("peak_height_m", "peak_x_m", "release_time_s", "in_bar_zone", "outcome",
              "decathlon_points"):
        assert k in s
    assert (len(head) - 1) / s["release_time_s"] >= 200      # dense: >= 200 rows per second
    r = vaultopt.load_result(out)
    assert r.kind == "simulate" and r.peak_height_m == pytest.approx(s["peak_height_m"])
    # never silently overwritten
    assert main(["simulate", str(REF), "--out", str(out)]) == 2
    assert "already exists" in capsys.readouterr().err


def test_simulate_without_torques_says_so(tmp_path):
    """A problem without [torques] and no --torques simulates zero torques: said on stderr."""
    text = REF.read_text()
    (tmp_path / "p.toml").write_text(text[:text.index("[torques]")])
    r = run("simulate", tmp_path / "p.toml", "--out", tmp_path / "out")
    assert r.returncode == 0, r.stderr
    assert ("vaultopt simulate: warning: no [torques] in the problem and no --torques: "
            "simulating zero joint torques") in r.stderr.splitlines()
    r = run("simulate", REF, "--out", tmp_path / "out2")
    assert r.returncode == 0 and "warning" not in r.stderr


def test_output_into_a_closed_pipe(tmp_path):
    """`vaultopt simulate ... | head -1`: no traceback, and the result is written."""
    r = subprocess.run(f"'{sys.executable}' -m vaultopt simulate '{REF}' --out '{tmp_path / 'o'}'"
                       f" | head -c 10; exit ${{PIPESTATUS[0]}}", shell=True, cwd=ROOT,
                       capture_output=True, text=True, executable="/bin/bash")
    assert "Traceback" not in r.stderr, r.stderr
    assert r.returncode in (0, 141) and (tmp_path / "o" / "summary.json").is_file()


def test_pole_calculator_json():
    r = run("pole", "--stiffness", 2522, "--length", 4.57, "--chord", 0.9 * 4.57, "--moment", 200,
            "--json")
    assert r.returncode == 0, r.stderr
    d = json.loads(r.stdout)
    assert d["normal_force_N"] == pytest.approx(1111.4, abs=0.05)
    for k in ("tangential_force_N", "strain_energy_J", "max_bending_moment_Nm"):
        assert k in d


def test_pole_calculator_outside_range():
    r = run("pole", "--stiffness", 2522, "--length", 4.57, "--chord", 4.6, "--moment", 0)
    assert r.returncode == 1 and "no compressive solution" in r.stdout


@pytest.mark.parametrize("text,fragment", [
    ("name = 'x'\n[athlete\n", "TOML"),
    (REF.read_text().replace("stiffness = 2522.0", "stiffness = -1.0"), "pole.stiffness"),
    (REF.read_text().replace("mass = 50.0", "mass = \"heavy\""), "athlete.segments[1].mass"),
    (REF.read_text() + "\n[limits]\nfoo = 1\n", "limits.foo"),
])
def test_bad_problem_one_line_no_traceback_nothing_written(tmp_path, text, fragment):
    bad = tmp_path / "bad.toml"
    bad.write_text(text)
    out = tmp_path / "never"
    r = run("simulate", bad, "--out", out)
    assert r.returncode == 2
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in r.stderr
    assert str(bad) in lines[0] and fragment in lines[0]
    assert not out.exists()


def test_every_command_has_help_with_an_example():
    for cmd in ("simulate", "optimise", "pole", "compare", "export"):
        r = run(cmd, "--help")
        assert r.returncode == 0 and "example:" in r.stdout, cmd
    r = run("--version")
    assert r.stdout.strip() == f"vaultopt {vaultopt.__version__}"


def test_version_imports_no_command_module():
    """``vaultopt --version`` builds no command's parser, so it loads no drawing module (it
    imported every command's module, matplotlib included: 0.9 s); ``--help`` still lists all."""
    code = ("import sys; from vaultopt.cli import main\n"
            "try:\n    main(['--version'])\nexcept SystemExit:\n    pass\n"
            "print('matplotlib' in sys.modules, 'vaultopt.cli.report' in sys.modules)")
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=ROOT)
    assert r.returncode == 0, r.stderr
    assert r.stdout.splitlines() == [f"vaultopt {vaultopt.__version__}", "False False"], r.stdout
    r = run("--help")
    assert r.returncode == 0 and "compare" in r.stdout and "sweep" in r.stdout
