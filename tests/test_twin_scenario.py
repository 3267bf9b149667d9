"""Scenario files: every mistake gets a one-line message naming the file and field; runs are reproducible."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
import yaml
from numpy.testing import assert_allclose

from aislemind import InputError
from aislemind.twin import builtin_scenarios, load_scenario, simulate, write_simulation

SCEN = Path(builtin_scenarios()["lab-1"]).parent


def write(tmp_path, doc, name="scenario.yaml"):
    f = tmp_path / name
    f.write_text(doc if isinstance(doc, str) else yaml.safe_dump(doc, sort_keys=False))
    return f


def base(**over):
    doc = {
        "warehouse": "lab",
        "resolution": 0.1,
        "goals": "lab",
        "robots": {"parked": [{"id": "parked", "node": "R15"}]},
        "worker": {"start": "R32", "script": [{"go": "R117"}]},
        "seed": 1,
    }
    for k, v in over.items():
        if v is None:
            doc.pop(k, None)
        else:
            doc[k] = v
    return doc


def test_builtin_scenarios_are_there_and_load():
    names = builtin_scenarios()
    assert {"lab-1", "lab-2", "large-known", "large-added", "large-24"} <= set(names)
    for name in names:
        sc = load_scenario(name)
        assert sc.name == name and sc.goals


def test_large_added_adds_brown_during_the_run():
    known = {g.id: g for g in load_scenario("large-known").goals}
    added = {g.id: g for g in load_scenario("large-added").goals}
    assert set(known) == set(added) == {"yellow", "brown", "cyan", "purple"}
    assert known["brown"].added_at is None
    assert added["brown"].added_at == 9.0
    assert (added["brown"].x, added["brown"].y) == (known["brown"].x, known["brown"].y)


def coarse(tmp_path, name):
    """A built-in scenario at 0.1 m with its robot files."""
    doc = yaml.safe_load(Path(builtin_scenarios()[name]).read_text())
    doc["resolution"] = 0.1
    if isinstance(doc.get("robots", {}).get("planned"), str):
        doc["robots"]["planned"] = str(SCEN / doc["robots"]["planned"])
    return write(tmp_path, doc, f"{name}.yaml")


def test_lab_1_tells_the_papers_story(tmp_path):
    r = simulate(coarse(tmp_path, "lab-1"))
    runs = [lab for i, lab in enumerate(r.truth) if i == 0 or r.truth[i - 1] != lab]
    assert runs == ["R117", "wandering", "P"]
    replans = [t for t, e in r.events if e.startswith("replanned to R117")]
    assert replans, r.events  # the robot cut the first path
    i = int(np.searchsorted(r.t, replans[0]))
    assert r.true_xy[i, 1] > 12.4  # still in the top aisle when it turned back
    assert r.true_xy[:, 1].min() < 2.5  # then took the bottom aisle
    assert math.dist(r.true_xy[-1], (1.5, 1.4)) < 0.5  # and ended at P
    # it walked past R17's aisle without turning in
    assert np.hypot(*(r.true_xy - (7.2, 4.4)).T).min() > 1.5
    assert r.robots.ids[0] == ("parked", "mobile")
    # HoloLens-like noise: centimetres
    err = np.hypot(*(r.xy - r.true_xy).T)
    assert 0.005 < np.median(err) < 0.1


def test_large_24_random_walk(tmp_path):
    doc = yaml.safe_load(Path(builtin_scenarios()["large-24"]).read_text())
    doc.update(resolution=0.2, duration=15.0)
    r = simulate(write(tmp_path, doc))
    assert len(r.robots.ids[0]) == 24
    assert r.t[-1] == pytest.approx(15.0)
    assert r.random_walk is not None
    assert r.robots.times[-1] == pytest.approx(15.0)


def test_simulation_is_reproducible_and_seed_matters(tmp_path):
    f = write(tmp_path, base(worker={"start": "R32", "script": [{"go": "R108"}, {"wander": 3}]}, noise="hololens"))
    a, b = simulate(f), simulate(f)
    assert_allclose(a.xy, b.xy, rtol=0, atol=0)
    assert a.truth == b.truth
    c = simulate(f, rng=np.random.default_rng(12345))
    assert not np.allclose(a.xy[: len(c)][:50], c.xy[:50])


def test_write_simulation_files(tmp_path):
    r = simulate(write(tmp_path, base(duration=5.0)))
    paths = write_simulation(r, tmp_path / "out")
    assert paths["poses"].read_text().splitlines()[0] == "t,x,y,theta"
    assert paths["truth"].read_text().splitlines()[0] == "t,truth"
    assert len(paths["poses"].read_text().splitlines()) == len(r) + 1 == 51 + 1
    goals = yaml.safe_load(paths["goals"].read_text())["goals"]
    assert [g["id"] for g in goals] == ["R117", "R17", "R108"]


def test_goal_times_reach_goals_yaml(tmp_path):
    goals = [{"id": "A", "node": "R117"}, {"id": "B", "node": "R17", "added_at": 3.0, "removed_at": 8.0}]
    r = simulate(write(tmp_path, base(goals=goals, duration=2.0, worker={"start": "R32", "script": [{"go": "A"}]})))
    out = yaml.safe_load(write_simulation(r, tmp_path / "o")["goals"].read_text())["goals"]
    assert out[1] == {"id": "B", "x": 7.2, "y": 4.4, "added_at": 3.0, "removed_at": 8.0}


def test_recorded_trajectory_instead_of_a_script(tmp_path):
    (tmp_path / "walk.csv").write_text("t,x,y,truth\n0,1.5,13.7,R117\n0.5,2.0,13.7,R117\n1.0,2.5,13.7,R117\n")
    r = simulate(write(tmp_path, base(worker={"trajectory": "walk.csv"})))
    assert_allclose(r.true_xy[:, 0], [1.5, 2.0, 2.5])
    assert r.truth == ("R117",) * 3
    assert r.robots.times[-1] == pytest.approx(1.0)


def test_go_to_a_point_and_a_layout_node(tmp_path):
    r = simulate(write(tmp_path, base(worker={"start": "R32", "script": [{"go": [6.0, 13.6]}, {"go": "R21"}]})))
    labels = list(dict.fromkeys(r.truth))
    assert labels == ["(6, 13.6)", "R21"]
    assert math.dist(r.true_xy[-1], (1.5, 10.6)) < 0.5


@pytest.mark.parametrize(
    ("over", "match"),
    [
        ({"warehouse": None}, r"field 'warehouse': Field required"),
        ({"warehouse": "atlantis"}, r"field 'warehouse': no such map file 'atlantis'"),
        ({"rate": 0}, r"field 'rate': Input should be greater than 0"),
        ({"colour": "red"}, r"field 'colour': Extra inputs are not permitted"),
        ({"noise": "loud"}, r"field 'noise"),
        ({"duration": -1}, r"field 'duration'"),
        ({"goals": "nowhere"}, r"field 'goals': no such goals file 'nowhere'"),
        ({"goals": [{"id": "A"}]}, r"field 'goals'.*needs either x and y, or node"),
        ({"worker": {"start": "R32"}}, r"field 'worker': give either a script or a trajectory"),
        (
            {"worker": {"start": "R32", "script": [{"go": "R117"}], "trajectory": "w.csv"}},
            r"field 'worker': give either",
        ),
        ({"worker": {"start": "R32", "script": []}}, r"field 'worker.script': the script has no steps"),
        ({"worker": {"script": [{"go": "R117"}]}}, r"field 'worker.start': missing"),
        (
            {"worker": {"start": "R999", "script": [{"go": "R117"}]}},
            r"field 'worker.start': no goal or layout node named 'R999'",
        ),
        (
            {"worker": {"start": [10.0, 7.5], "script": [{"go": "R117"}]}},
            r"field 'worker.start': \(10.00, 7.50\) is not on the walkable floor",
        ),
        (
            {"worker": {"start": "R32", "script": [{"run": "R117"}]}},
            r"field 'worker.script.0': a step needs exactly one of 'go', 'wait' or 'wander'",
        ),
        (
            {"worker": {"start": "R32", "script": [{"go": "R999"}]}},
            r"field 'worker.script.0.go': no goal or layout node named 'R999'",
        ),
        (
            {"worker": {"start": "R32", "script": [{"go": "R117"}, {"wait": -2}]}},
            r"field 'worker.script.1.wait': Input should be greater than or equal to 0",
        ),
        (
            {"worker": {"start": "R32", "script": [{"go": "R117", "until_node": "Q"}]}},
            r"field 'worker.script.0.until_node': no goal or layout node named 'Q'",
        ),
        (
            {"worker": {"start": "R32", "script": [{"go": "R117", "hesitate_at": ["Q"]}]}},
            r"field 'worker.script.0.hesitate_at': no goal or layout node named 'Q'",
        ),
        ({"worker": {"start": "R32", "script": [{"go": "R117", "speed": "fast"}]}}, r"field 'worker.script.0.speed'"),
        (
            {"worker": {"start": "R32", "script": [{"go": "R117"}], "params": {"speed": 0}}},
            r"field 'worker.params.speed'",
        ),
        ({"worker": {"trajectory": "missing.csv"}}, r"field 'worker.trajectory':.*cannot read trajectory file"),
        ({"robots": {"parked": [{"node": "Q"}]}}, r"field 'robots.parked.0.node': the layout has no node 'Q'"),
        ({"robots": {"parked": [{"x": 1.0}]}}, r"field 'robots.parked.0': give either node, or x and y"),
        ({"robots": {"planned": "nothere.json"}}, r"field 'robots.planned': no such planned-path file 'nothere.json'"),
        (
            {"robots": {"planned": [{"id": "m", "path": [{"node": "Q"}]}]}},
            r"field 'robots.planned': field 'robots.0.path.0.node': the layout has no node 'Q'",
        ),
        ({"robots": {"random_walk": {"count": 500}}}, r"field 'robots.random_walk.count': 500 robots do not fit"),
        (
            {"robots": {"random_walk": {"count": 2, "groups": [["Q"]]}}},
            r"field 'robots.random_walk.groups.0': the layout has no node 'Q'",
        ),
        ({"robots": {"radius": -1}}, r"field 'robots.radius'"),
        (
            {"robots": {"parked": [{"id": "m", "node": "R15"}], "planned": [{"id": "m", "path": [{"node": "R106"}]}]}},
            r"field 'robots': robot id 'm' is used twice",
        ),
    ],
)
def test_scenario_errors_name_file_and_field(tmp_path, over, match):
    f = write(tmp_path, base(**over))
    with pytest.raises(InputError, match=r"scenario\.yaml: " + match):
        load_scenario(f)


def test_scenario_not_yaml_or_not_found(tmp_path):
    with pytest.raises(InputError, match=r"scenario\.yaml: not valid YAML"):
        load_scenario(write(tmp_path, "worker: [unclosed"))
    with pytest.raises(
        InputError, match=r"nope: no such scenario file, and not a built-in scenario \(built-in: .*lab-1"
    ):
        load_scenario("nope")


def test_after_the_script_the_worker_stands_until_duration(tmp_path):
    r = simulate(write(tmp_path, base(duration=12.0, worker={"start": "R32", "script": [{"go": "R29"}]})))
    assert r.t[-1] == pytest.approx(12.0)
    arrived = r.truth.index("standing")
    assert set(r.truth[:arrived]) == {"R29"} and set(r.truth[arrived:]) == {"standing"}
    assert np.hypot(*(r.true_xy[arrived:] - r.true_xy[arrived]).T).max() < 0.2
    assert (r.step[arrived:] == -1).all()
