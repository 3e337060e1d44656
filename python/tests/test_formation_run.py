"""`formation.run`, `formation.Sim` and the errors they raise (needs the built extension)."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

import formation
from formation import Run, ScenarioError, Sim, UsageError

SCENARIOS = Path(__file__).resolve().parents[2] / "scenarios"
SUMMARY_KEYS = {"scenario", "dt", "steps", "robots", "followers", "leader", "links",
                "schema_version", "diverged", "provenance"}


@pytest.fixture(scope="module")
def short_run(tmp_path_factory) -> Run:
    """paper-line for 0.5 s (1,000 steps of 0.5 ms), in-process, with figures."""
    out = tmp_path_factory.mktemp("run") / "paper-line"
    return formation.run("paper-line", out=out, duration=0.5)


def test_a_run_has_its_summary_log_table_and_figures(short_run):
    assert short_run.folder.is_dir() and "paper-line" in repr(short_run)
    s = short_run.summary
    assert SUMMARY_KEYS <= set(s)
    assert s["steps"] == 1000 and len(s["followers"]) == 2 and s["diverged"] is None
    log = short_run.log
    assert log.shape == (1001,) and log["robots"].shape == (1001, 3)
    assert log["step"][0] == 0 and log["step"][-1] == 1000
    df = short_run.to_pandas()
    assert {"step", "t", "robot", "parent", "x", "y", "theta", "err_l", "err_phi"} <= set(df)
    assert len(df) == 1001 * 3
    names = {p.name for p in short_run.figures()}
    assert {"trajectories.png", "trajectories.svg", "errors.png", "errors.svg"} <= names


def test_a_bad_field_in_toml_text_is_named_with_its_line_and_column(tmp_path):
    lines = (SCENARIOS / "paper-line.toml").read_text().splitlines()
    at = lines.index("[leader]") + 1  # 0-based index of the line after [leader]
    lines.insert(at, "speed = 3")
    with pytest.raises(ScenarioError) as info:
        formation.run("\n".join(lines) + "\n", out=tmp_path / "x", duration=0.1)
    e = info.value
    assert e.file == "<string>" and e.line == at + 1 and e.column >= 1
    assert e.field == "leader.speed" and "speed" in str(e)


@pytest.mark.parametrize("overrides", [{"latency": "-5ms"}, {"no_such_option": 3}])
def test_a_bad_option_is_refused_before_a_run(tmp_path, overrides):
    with pytest.raises((UsageError, ScenarioError)):
        formation.run("paper-line", out=tmp_path / "x", duration=0.1, **overrides)
    assert not (tmp_path / "x" / "log.bin").exists()


def test_an_unknown_option_is_a_usage_error_and_a_value_error(tmp_path):
    with pytest.raises(ValueError):
        Sim("paper-line", out=tmp_path / "x", no_such_option=True)


def test_a_stepped_sim_writes_the_bytes_of_an_in_process_run(tmp_path):
    opts = {"duration": 0.25, "seed": 5, "latency": "2ms", "loss": 0.2}
    ran = formation.run("chain-10", out=tmp_path / "run", plots=False, **opts)
    with Sim("chain-10", out=tmp_path / "sim", **opts) as sim:
        assert sim.k == 0 and not sim.done and sim.robots == 10 and sim.parents[0] == -1
        for _ in range(3):
            assert sim.step()
        assert sim.k == 3 and math.isclose(sim.t, 3 * sim.dt)
        assert sim.step(steps=397)
        assert not sim.step(steps=100)
        assert sim.done and sim.k == sim.steps == 500 and sim.diverged() is None
        live = sim.log()
    done = sim.close()
    assert (done.folder / "log.bin").read_bytes() == (ran.folder / "log.bin").read_bytes()
    assert live.dtype == ran.log.dtype and live.tobytes() == np.asarray(ran.log).tobytes()
    assert done.summary["followers"] == ran.summary["followers"]


def test_a_python_command_drives_its_robot_and_the_rest_keep_their_laws(tmp_path):
    with Sim("paper-line", out=tmp_path / "sim", duration=1, level="kinematic") as sim:
        assert sim.level == "kinematic" and sim.parents == [-1, 0, 0]
        start = sim.states
        assert start.dtype.names == ("x", "y", "theta", "v", "w", "a_v", "a_w")
        obs = sim.observation(2)
        assert obs["l_d"] == 100.0 and math.isclose(obs["phi_d"], 1.5 * math.pi)
        assert obs["age"] <= 1 and obs["e_l"] < 0  # 360 px from the leader, slot at 100 px
        sim.step({2: (10.0, 0.0)}, steps=100)  # 10 px/s straight on for 0.05 s
        end = sim.states
        moved = math.hypot(end["x"][2] - start["x"][2], end["y"][2] - start["y"][2])
        assert math.isclose(moved, 10.0 * 100 * sim.dt, rel_tol=1e-9)
        assert end["theta"][2] == start["theta"][2] and end["v"][2] == 10.0
        assert end["v"][1] != 0.0  # robot 1 drives on its shipped law
        gap, i, j = sim.min_distance()
        assert gap > 0 and i != j
        assert sim.summary()["steps"] == 99  # the last step recorded (0 to 99)
        log = sim.log()
        assert log["step"][0] == 0 and log["step"][-1] in (99, 100)
        assert log["robots"]["v_d"][log["step"] == 99, 2].tolist() == [10.0]


def test_stepping_past_the_end_raises(tmp_path):
    with Sim("paper-line", out=tmp_path / "sim", duration=0.01) as sim:
        assert not sim.step(steps=sim.steps)
        with pytest.raises(RuntimeError):
            sim.step()


def test_a_diverging_run_raises_diverged_with_robot_step_and_quantity(tmp_path):
    # Half-second steps of the dynamic level: the torque loop runs away within three steps.
    with pytest.raises(formation.Diverged) as e:
        formation.run("paper-line", out=tmp_path / "d", dt=0.5, duration=200, level="dynamic",
                      plots=False)
    d = e.value
    assert (d.robot, d.step, d.quantity) == (1, 3, "tau_a")
    assert Path(d.folder) == tmp_path / "d" and (tmp_path / "d" / "summary.json").exists()
    assert "robot 1 diverged at step 3" in str(d)


def test_a_python_command_that_runs_away_ends_the_sim_where_it_diverged(tmp_path):
    with Sim("paper-line", out=tmp_path / "s", duration=1, level="kinematic") as sim:
        assert sim.step({1: (1e13, 0.0)}) is False
        assert sim.done and sim.diverged() == (1, 0, "v_d")
        assert len(sim.log()) == 1
