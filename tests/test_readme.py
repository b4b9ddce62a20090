"""The README's sample output is what the commands print
(tools/readme_sample.py): simulate's table, the ticks at the limit, the
suite's sizes."""

import importlib.util
from pathlib import Path

import pytest

_PATH = Path(__file__).resolve().parents[1] / "tools" / "readme_sample.py"
_spec = importlib.util.spec_from_file_location("readme_sample", _PATH)
readme_sample = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(readme_sample)

SAMPLE = """# x
The whole suite (10 tests) took 1 min; (7 tests, 5 s), the quick run.

What `exo-drake simulate` printed on a machine:

```
wecc / transparent, 10.0 s simulated at 1.50x real time
max |motor torque| 80.0 Nm (9 ticks at the limit), fault ticks 0
```

All 9 ticks at 80 Nm are double-stance hip events.
"""
SIM = ("wecc / transparent, 10.0 s simulated at 2.10x real time\n"
       "max |motor torque| 80.0 Nm (11 ticks at the limit), fault ticks 0")


def test_drift_names_each_difference_and_rewrite_removes_it():
    problems = readme_sample.drift(SAMPLE, SIM, 12, 7)
    assert len(problems) == 3
    assert "simulate's output differs" in problems[0]
    assert "'All 9 ticks at 80 Nm', simulate prints 11" in problems[1]
    assert "whole suite 10 tests, pytest collects 12" in problems[2]
    fixed = readme_sample.rewrite(SAMPLE, SIM, 12, 7)
    assert readme_sample.drift(fixed, SIM, 12, 7) == []
    assert "All 11 ticks at 80 Nm" in fixed and "(12 tests)" in fixed
    assert "at 2.10x real time" in fixed


def test_the_real_time_factor_is_measured_not_compared():
    other = SIM.replace("2.10x", "0.95x").replace("11 ticks", "9 ticks")
    assert readme_sample.drift(SAMPLE.replace("1.50x", "3.00x"), other,
                               10, 7) == []


@pytest.mark.slow
def test_readme_matches_what_the_commands_print():
    text = readme_sample.README.read_text()
    problems = readme_sample.drift(text, readme_sample.simulate_output(),
                                   readme_sample.collected(),
                                   readme_sample.collected("not slow"))
    assert problems == [], ("\n".join(problems)
                            + "\n(python tools/readme_sample.py --write "
                              "regenerates them)")
