"""The pure-Python parts of `formation`: they need neither the extension nor a run."""

from __future__ import annotations

import json
import math
import pickle
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

PYTHON_DIR = Path(__file__).resolve().parents[1]
if str(PYTHON_DIR) not in sys.path:
    sys.path.append(str(PYTHON_DIR))

from formation import errors  # noqa: E402
from formation._args import command_args, option_words, scenario_args  # noqa: E402
from formation.log import (  # noqa: E402
    open_log, record_dtype, records_from_bytes, records_from_image)


def test_overrides_become_command_line_words_in_order():
    words = option_words({"duration": 20, "latency": "50ms", "loss": 0.1, "reorder": True,
                          "stale": None, "quiet": False, "log_every": 10,
                          "event": ["t=20s link=3 outage=true", "t=25s link=3 outage=false"],
                          "out": Path("runs/x"), "dt": np.float64(0.1 + 0.2)})
    assert words == ["--duration", "20", "--latency", "50ms", "--loss", "0.1", "--reorder",
                     "--log-every", "10", "--event", "t=20s link=3 outage=true",
                     "--event", "t=25s link=3 outage=false", "--out", "runs/x",
                     "--dt", "0.30000000000000004"]


def test_a_scenario_is_a_name_a_path_or_toml_text():
    assert scenario_args("chain-10") == ("chain-10", None)
    assert scenario_args(Path("s/x.toml")) == ("s/x.toml", None)
    assert scenario_args("[leader]\npose = [0, 0, 0]") == ("<string>", "[leader]\npose = [0, 0, 0]")
    assert scenario_args('name = "x"\n') == ("<string>", 'name = "x"\n')
    args, text = command_args("paper-line", ["--in-process"], {"seed": 3})
    assert (args, text) == (["paper-line", "--in-process", "--seed", "3"], None)


def test_every_error_keeps_its_arguments_prints_its_message_and_pickles():
    cases = [
        errors.ScenarioError("<string>:3:1: leader.speed: unknown field", "<string>", 3, 1,
                             "leader.speed"),
        errors.UsageError("error: unexpected argument '--bogus' found"),
        errors.RunError("the plant exited", "runs/x"),
        errors.Diverged("robot 2 diverged at step 7: v", 2, 7, "v", "runs/x"),
    ]
    for e in cases:
        assert isinstance(e, errors.FormationError)
        assert str(e) == e.message
        back = pickle.loads(pickle.dumps(e))
        assert type(back) is type(e) and back.args == e.args and vars(back) == vars(e)
    assert isinstance(cases[1], ValueError)
    assert (cases[0].file, cases[0].line, cases[0].column, cases[0].field) == \
        ("<string>", 3, 1, "leader.speed")
    assert (cases[3].robot, cases[3].step, cases[3].quantity, cases[3].folder) == \
        (2, 7, "v", "runs/x")


def _header(robots: int) -> dict:
    """A log header with the entry layout of docs/log-format.md."""
    f8 = ["x", "y", "theta", "v", "w", "a_v", "a_w"]
    entry = [{"name": n, "dtype": "<f8", "offset": 8 * i} for i, n in enumerate(f8)]
    entry += [{"name": "cmd_step", "dtype": "<u8", "offset": 56},
              {"name": "robot", "dtype": "<u4", "offset": 64},
              {"name": "mode", "dtype": "<u4", "offset": 68}]
    entry += [{"name": n, "dtype": "<f8", "offset": 72 + 8 * i} for i, n in
              enumerate(["v_d", "w_d", "r_v", "r_w", "tau_l", "tau_a", "m_hat", "i_hat"])]
    entry += [{"name": "parent_age", "dtype": "<u8", "offset": 136},
              {"name": "link_fate", "dtype": "<u8", "offset": 144}]
    return {"format": "formation-log", "version": 2, "scenario": "t", "dt": 0.0005, "steps": 4,
            "log_every": 1, "level": "dynamic",
            "robots": [{"id": i, "parent": None if i == 0 else 0, "l_d": None if i == 0 else 60.0,
                        "phi_d": None if i == 0 else math.pi} for i in range(robots)],
            "record_bytes": 8 + 152 * robots, "entry_bytes": 152,
            "record": [{"name": "step", "dtype": "<u8", "offset": 0}], "entry": entry}


def _write_log(path: Path, hdr: dict, records: np.ndarray, tail: bytes = b"") -> None:
    """Writes a format-2 log.bin: magic, records offset, padded header, records."""
    text = json.dumps(hdr).encode()
    start = -(-(16 + len(text)) // 8) * 8
    path.write_bytes(b"FMLOG\0\0\x02" + start.to_bytes(8, "little")
                     + text.ljust(start - 16) + records.tobytes() + tail)


def test_records_from_bytes_equals_the_memmap_of_the_same_log(tmp_path):
    hdr = _header(3)
    rec = np.zeros(5, record_dtype(hdr))
    rec["step"] = np.arange(5)
    rec["robots"]["x"] = np.arange(15.0).reshape(5, 3)
    rec["robots"]["robot"] = np.arange(3)
    _write_log(tmp_path / "log.bin", hdr, rec)
    log = open_log(tmp_path)
    live = records_from_bytes(json.dumps(hdr), rec.tobytes())
    assert log.end == "complete"
    assert live.dtype == log.records.dtype and live.tobytes() == log.records.tobytes()
    assert live["robots"]["x"][:, 1].tolist() == [1.0, 4.0, 7.0, 10.0, 13.0]
    with pytest.raises(ValueError):
        records_from_bytes(hdr, rec.tobytes()[:-1])
    image_hdr, image = records_from_image((tmp_path / "log.bin").read_bytes())
    assert image_hdr == hdr and image.tobytes() == log.records.tobytes()


def test_a_torn_log_keeps_its_complete_records(tmp_path):
    hdr = _header(2)
    rec = np.zeros(3, record_dtype(hdr))
    rec["step"] = np.arange(3)
    _write_log(tmp_path / "log.bin", hdr, rec, tail=b"\0" * 20)
    log = open_log(tmp_path / "log.bin")
    assert len(log.records) == 3 and log.end.startswith("torn: ends at step 2 of 4")


def _python(code: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                          cwd=PYTHON_DIR, check=False)


def test_formation_log_stays_importable_without_the_extension():
    done = _python("import sys; import formation_log as fl; "
                   "assert 'formation._core' not in sys.modules; "
                   "print(fl.open_log.__name__, fl._wrap.__name__, fl.records_from_bytes.__name__)")
    assert done.returncode == 0, done.stderr
    assert done.stdout.split() == ["open_log", "_wrap", "records_from_bytes"]


def test_importing_formation_loads_neither_numpy_nor_the_extension():
    done = _python("import sys, formation; "
                   "assert 'numpy' not in sys.modules, 'numpy'; "
                   "assert 'formation._core' not in sys.modules, '_core'; "
                   "print(formation.__version__)")
    assert done.returncode == 0, done.stderr
    assert done.stdout.strip() == "0.1.0"
