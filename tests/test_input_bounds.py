"""Bounded inputs (docs/security.md, "Files from others"): a scenario file
names LCM buses of udpm:// or memq:// only and files under its own folder or
models/ only (the command line names any); every YAML the project reads is
bounded in size, nesting, aliases and expanded nodes before anything is
expanded; every error is one line with the value cut short; a file that is
not a gait design is a one-line error naming person.gait_file."""

import shutil
import time
import tracemalloc
from pathlib import Path

import pytest

from exo_drake.cli.main import main
from exo_drake.config import yaml_io
from exo_drake.config.checker import short
from exo_drake.config.params import MODELS_DIR, ParamError, load_params
from exo_drake.config.scenario import ScenarioError, load_scenario
from exo_drake.station.gait_design import GaitError, load_gait_design

# nine anchors nine deep: 9^9 = 387,420,489 strings once expanded
LAUGHS = """duration: [&a [lol,lol,lol,lol,lol,lol,lol,lol,lol],
  &b [*a,*a,*a,*a,*a,*a,*a,*a,*a], &c [*b,*b,*b,*b,*b,*b,*b,*b,*b],
  &d [*c,*c,*c,*c,*c,*c,*c,*c,*c], &e [*d,*d,*d,*d,*d,*d,*d,*d,*d],
  &f [*e,*e,*e,*e,*e,*e,*e,*e,*e], &g [*f,*f,*f,*f,*f,*f,*f,*f,*f],
  &h [*g,*g,*g,*g,*g,*g,*g,*g,*g], &i [*h,*h,*h,*h,*h,*h,*h,*h,*h]]
"""
GAIT = MODELS_DIR / "gait_reference.yaml"


def _scenario(folder: Path, text: str, name: str = "scenario.yaml") -> Path:
    folder.mkdir(parents=True, exist_ok=True)
    p = folder / name
    p.write_text(text)
    return p


def _one_line(e) -> str:
    text = str(e.value)
    assert "\n" not in text.strip(), text
    return text


# -- LCM URLs -----------------------------------------------------------------
@pytest.mark.parametrize("url", [
    "file:///tmp/victim?mode=w", "file://victim", "tcpq://127.0.0.1:7700",
    "udpm://239.255.76.67:7667?ttl=0&x=$(rm)", "memq://a/../b", "udpm://"])
def test_a_scenario_file_names_udpm_or_memq_only(tmp_path, url):
    # file:// would write (mode=w truncated a victim file to 0 bytes) or read
    # any file; tcpq:// connects anywhere; neither is a bus the project uses
    p = _scenario(tmp_path, f'lcm_buses:\n  default:\n    lcm_url: "{url}"\n')
    with pytest.raises(ScenarioError) as e:
        load_scenario(p)
    msg = _one_line(e)
    assert msg.startswith("lcm_buses.default.lcm_url: must be udpm://"), msg
    assert "only from the command line" in msg


@pytest.mark.parametrize("url", ["udpm://239.255.76.67:7667?ttl=0",
                                 "udpm://239.255.76.67:7667", "memq://",
                                 "memq://null"])
def test_the_project_buses_load_from_a_file(tmp_path, url):
    p = _scenario(tmp_path, f'lcm_buses:\n  default:\n    lcm_url: "{url}"\n')
    assert load_scenario(p).lcm_buses["default"].lcm_url == url


def test_the_command_line_names_any_lcm_provider(tmp_path):
    # the user typed it: --lcm-url / --set lcm_url= over a file's bus
    p = _scenario(tmp_path, 'lcm_url: "memq://null"\n')
    for item in ("lcm_url=tcpq://127.0.0.1:7700",
                 "lcm_buses.default.lcm_url=file:///tmp/x.lcmlog?mode=w"):
        s = load_scenario(p, [item])
        assert s.lcm_buses["default"].lcm_url == item.split("=", 1)[1]


def test_hardware_refuses_a_file_url_before_opening_it(tmp_path):
    victim = tmp_path / "victim.txt"
    victim.write_text("x" * 999 + "\n")
    p = _scenario(tmp_path, f'lcm_url: "file://{victim}?mode=w"\n')
    with pytest.raises(SystemExit) as e:
        main(["hardware", "--insecure", "--scenario", str(p),
              "--duration", "0.01"])
    assert "lcm_buses.default.lcm_url: must be udpm://" in _one_line(e)
    assert victim.stat().st_size == 1000


# -- YAML bounds ----------------------------------------------------------------
def test_billion_laughs_is_refused_before_expansion(tmp_path):
    # 325 bytes standing for 387 million strings: refused on the parser's
    # events, in a few ms and well under 10 MB of Python allocations (the
    # loader before the bounds expanded it: 6.3 GB and a 2 GB error line)
    assert len(LAUGHS.encode()) < 400
    p = _scenario(tmp_path, LAUGHS)
    tracemalloc.start()
    t0 = time.perf_counter()
    try:
        with pytest.raises(ScenarioError) as e:
            load_scenario(p)
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    assert time.perf_counter() - t0 < 10.0   # a bound on a hang, not a timing
    assert peak < 10e6, peak
    msg = _one_line(e)
    assert msg.endswith("YAML of more than 100000 nodes once its aliases are "
                        "expanded (line 4)"), msg
    assert len(msg) < 200


@pytest.mark.parametrize("text, says", [
    ("a: " + "[" * 33 + "]" * 33 + "\n", "nested deeper than 32 levels"),
    ("a: &x 1\n" + "".join(f"b{i}: *x\n" for i in range(101)),
     "more than 100 aliases"),
    ("#" * (1 << 20) + "\n", "longer than 1048576 characters"),
])
def test_yaml_bounds(text, says):
    with pytest.raises(yaml_io.YamlBoundsError) as e:
        yaml_io.check_bounds(text)
    assert says in str(e.value)


def test_the_shipped_yaml_is_within_the_bounds():
    # every file of models/ (the project's own configs) passes, aliases and
    # all; a small alias is fine
    for f in MODELS_DIR.rglob("*.yaml"):
        yaml_io.read_yaml(f)
    assert yaml_io.safe_load("a: &x [1, 2]\nb: *x\n") == {"a": [1, 2],
                                                          "b": [1, 2]}


def test_every_yaml_reader_is_bounded(tmp_path):
    # a params file, an override value, a gait design: the same bounds
    bad = tmp_path / "laughs.yaml"
    bad.write_text(LAUGHS.replace("duration", "control_period"))
    with pytest.raises(ParamError) as e:
        load_params(bad)
    assert "once its aliases are expanded" in _one_line(e)
    with pytest.raises(ScenarioError) as e:
        load_scenario(None, ["duration=" + LAUGHS.split(": ", 1)[1]])
    assert "once its aliases are expanded" in _one_line(e)
    with pytest.raises(GaitError) as e:
        load_gait_design(bad)
    assert "once its aliases are expanded" in _one_line(e)


def test_a_file_is_read_no_further_than_the_bound(tmp_path):
    # /dev/zero-like input: the reader stops after MAX_BYTES + 1 characters
    with pytest.raises(yaml_io.YamlBoundsError):
        yaml_io.read_yaml("/dev/zero")


# -- one line, the value cut short ---------------------------------------------
def test_short_is_bounded_whatever_the_value():
    # a list standing for 9^9 items (shared, not expanded) and a 10 MB string
    big = ["lol"] * 9
    for _ in range(8):
        big = [big] * 9
    for value in (big, "x" * 10_000_000, {i: i for i in range(10**5)}):
        t0 = time.perf_counter()
        text = short(value)
        assert time.perf_counter() - t0 < 1.0
        assert len(text) <= 80, text


def test_a_long_value_in_a_scenario_is_cut_short(tmp_path):
    p = _scenario(tmp_path, "duration: " + "x" * 100_000 + "\n")
    with pytest.raises(ScenarioError) as e:
        load_scenario(p)
    msg = _one_line(e)
    assert msg.startswith(f"scenario file {p}: duration: cannot read 'xxx")
    assert "..." in msg and len(msg) < 400, len(msg)
    p = _scenario(tmp_path, "drive: " + "y" * 100_000 + "\n")
    with pytest.raises(ScenarioError) as e:
        load_scenario(p)
    msg = _one_line(e)
    assert msg.startswith("drive: must be one of ['on', 'no-drive'], got 'yyy")
    assert len(msg) < 200, len(msg)
    # an integer yaml refuses to build (over 4300 digits): one line too
    for item in ("seed: " + "1" * 5000, "subject: {body_mass: [" +
                 ", ".join(["1"] * 5000) + "]}"):
        with pytest.raises(ScenarioError) as e:
            load_scenario(_scenario(tmp_path, item + "\n"))
        assert len(_one_line(e)) < 400


# -- paths read from a scenario ------------------------------------------------
@pytest.fixture
def folders(tmp_path):
    mine, other = tmp_path / "mine", tmp_path / "elsewhere"
    mine.mkdir()
    other.mkdir()
    shutil.copy(GAIT, mine / "gait.yaml")
    shutil.copy(GAIT, other / "gait.yaml")
    return mine, other


@pytest.mark.parametrize("field", ["person.gait_file", "person.impedance_file",
                                   "params_file"])
def test_a_scenario_file_names_files_under_its_folder_or_models(
        folders, field):
    mine, other = folders
    key, _, sub = field.rpartition(".")
    for target in ("/etc/hostname", str(other / "gait.yaml"),
                   "../elsewhere/gait.yaml"):
        text = (f"{key}:\n  {sub}: {target}\n" if key else
                f"{sub}: {target}\n")
        p = _scenario(mine, text, "s.yaml")
        with pytest.raises(ScenarioError) as e:
            load_scenario(p)
        msg = _one_line(e)
        assert msg.startswith(f"{field}: ") and "is outside the scenario's " \
            f"folder {mine} and the project's models/" in msg, msg
        assert f"--set {field}=PATH" in msg


def test_a_link_out_of_the_folder_is_outside(folders):
    mine, other = folders
    (mine / "link.yaml").symlink_to(other / "gait.yaml")
    p = _scenario(mine, "person:\n  gait_file: link.yaml\n")
    with pytest.raises(ScenarioError) as e:
        load_scenario(p)
    assert "is outside the scenario's folder" in _one_line(e)


def test_files_beside_the_scenario_or_in_models_load(folders, monkeypatch):
    mine, other = folders
    monkeypatch.chdir(other)   # a relative path is the scenario's folder's
    s = load_scenario(_scenario(mine, "person:\n  gait_file: gait.yaml\n"))
    assert s.person.gait_file == str(mine / "gait.yaml")
    s = load_scenario(_scenario(mine, f"person:\n  gait_file: {GAIT}\n"))
    assert s.person.gait_file == str(GAIT)


def test_the_command_line_names_any_file(folders):
    mine, other = folders
    p = _scenario(mine, f"person:\n  gait_file: {other / 'gait.yaml'}\n")
    for item in (f"person.gait_file={other / 'gait.yaml'}",
                 f"person={{gait_file: {other / 'gait.yaml'}}}"):
        s = load_scenario(p, [item])
        assert s.person.gait_file == str(other / "gait.yaml")
    # a recorded run's scenario.yaml is read to analyse the run (its paths
    # were checked when it was made)
    assert load_scenario(p, recorded=True).person.gait_file == \
        str(other / "gait.yaml")


# -- a bad gait file ------------------------------------------------------------
def test_a_bad_gait_file_is_one_line(tmp_path, capsys):
    g = tmp_path / "gait.yaml"
    g.write_text("- 1\n- 2\n")
    with pytest.raises(GaitError) as e:
        load_gait_design(g)
    assert _one_line(e) == (f"person.gait_file {g}: YAML root was a <class "
                            "'list'> but should have been a dict")
    p = _scenario(tmp_path, "person:\n  gait_file: gait.yaml\n")
    with pytest.raises(SystemExit) as e:
        main(["simulate", "--scenario", str(p), "--duration", "0.05",
              "--out", str(tmp_path / "run")])
    assert _one_line(e).startswith(
        f"exo-drake simulate: error: person.gait_file {g}: YAML root was")
    assert not (tmp_path / "run" / "metrics.json").exists()
