"""``aislemind estimate --bag``: ROS 2 (sqlite3, MCAP) and ROS 1 bags written here with
``rosbags`` itself give the same estimates as the same poses, robots and map as CSV, JSON
Lines and a map file; bad bags, missing topics and wrong types give one line."""

from __future__ import annotations

import csv
import json
import math
from pathlib import Path

import numpy as np
import pytest

from aislemind.cli import main
from aislemind.io import read_poses, read_robots
from aislemind.io._bag import PEOPLE_MSGS, occupancy_grid_from_msg, read_bag
from aislemind.maps import load_map
from aislemind.twin import simulate, write_simulation

pytest.importorskip("rosbags")

from rosbags.rosbag1 import Writer as Writer1  # noqa: E402
from rosbags.rosbag2 import StoragePlugin  # noqa: E402
from rosbags.rosbag2 import Writer as Writer2  # noqa: E402
from rosbags.typesys import Stores, get_types_from_msg, get_typestore  # noqa: E402

DAY0_NS = 1_797_292_800 * 1_000_000_000  # 2026-12-15T00:00:00Z: stamps as a robot would send them


@pytest.fixture(scope="module")
def sim(tmp_path_factory):
    d = tmp_path_factory.mktemp("sim")
    write_simulation(simulate("lab-1"), d)
    return d


@pytest.fixture(scope="module")
def reference(sim, tmp_path_factory):
    out = tmp_path_factory.mktemp("ref") / "ref.csv"
    assert main(["estimate", "--map", "lab", "--poses", str(sim / "poses.csv"), "--robots", str(sim / "robots.jsonl"),
                 "--goals", str(sim / "goals.yaml"), "-o", str(out)]) == 0
    return read_csv(out)


def read_csv(path: Path) -> tuple[list[str], np.ndarray, list[str]]:
    with path.open() as fh:
        rows = list(csv.reader(fh))
    header, body = rows[0], rows[1:]
    si = header.index("state")
    num = np.array([[float(v) for i, v in enumerate(r) if i != si] for r in body])
    return header, num, [r[si] for r in body]


def assert_same_csv(a, b) -> None:
    ha, na, sa = a
    hb, nb, sb = b
    assert ha == hb and sa == sb and na.shape == nb.shape and len(na) > 100
    np.testing.assert_allclose(na, nb, rtol=0, atol=1e-9)


def typestore(ros1: bool):
    ts = get_typestore(Stores.ROS1_NOETIC if ros1 else Stores.ROS2_HUMBLE)
    types = {}
    for name, text in PEOPLE_MSGS.items():
        types.update(get_types_from_msg(text, name))
    ts.register(types)
    return ts


class Msgs:
    """Message constructors of one type store (ROS 1 headers have a seq)."""

    def __init__(self, ts, ros1: bool) -> None:
        self.ts, self.ros1 = ts, ros1
        T = ts.types
        self.Time, self.Point, self.Quat, self.Pose = (T["builtin_interfaces/msg/Time"], T["geometry_msgs/msg/Point"],
                                                       T["geometry_msgs/msg/Quaternion"], T["geometry_msgs/msg/Pose"])
        self.T = T

    def header(self, ns: int, frame: str = "map"):
        stamp = self.Time(sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000)
        if self.ros1:
            return self.T["std_msgs/msg/Header"](seq=0, stamp=stamp, frame_id=frame)
        return self.T["std_msgs/msg/Header"](stamp=stamp, frame_id=frame)

    def pose(self, x: float, y: float, th: float = 0.0):
        return self.Pose(position=self.Point(x=x, y=y, z=0.0),
                         orientation=self.Quat(x=0.0, y=0.0, z=math.sin(th / 2), w=math.cos(th / 2)))

    def pose_stamped(self, ns, x, y, th):
        return self.T["geometry_msgs/msg/PoseStamped"](header=self.header(ns), pose=self.pose(x, y, th))

    def pose_cov(self, ns, x, y, th):
        pwc = self.T["geometry_msgs/msg/PoseWithCovariance"](pose=self.pose(x, y, th), covariance=np.zeros(36))
        return self.T["geometry_msgs/msg/PoseWithCovarianceStamped"](header=self.header(ns), pose=pwc)

    def odometry(self, ns, x, y):
        T = self.T
        pwc = T["geometry_msgs/msg/PoseWithCovariance"](pose=self.pose(x, y), covariance=np.zeros(36))
        zero = T["geometry_msgs/msg/Vector3"](x=0.0, y=0.0, z=0.0)
        twc = T["geometry_msgs/msg/TwistWithCovariance"](twist=T["geometry_msgs/msg/Twist"](linear=zero, angular=zero),
                                                         covariance=np.zeros(36))
        return T["nav_msgs/msg/Odometry"](header=self.header(ns, "odom"), child_frame_id="base_link", pose=pwc, twist=twc)

    def pose_array(self, ns, pts):
        return self.T["geometry_msgs/msg/PoseArray"](header=self.header(ns), poses=[self.pose(x, y) for x, y in pts])

    def people(self, ns, persons):
        P = self.T["people_msgs/msg/Person"]
        ppl = [P(name=n, position=self.Point(x=x, y=y, z=0.0), velocity=self.Point(x=0.0, y=0.0, z=0.0),
                 reliability=1.0, tagnames=[], tags=[]) for n, x, y in persons]
        return self.T["people_msgs/msg/People"](header=self.header(ns), people=ppl)

    def occupancy(self, ns, grid):
        T = self.T
        data = np.where(grid.free, 0, np.where(grid.unknown if grid.unknown is not None else False, -1, 100)).astype(np.int8)
        ox, oy, yaw = grid.origin
        kw = {"map_load_time": self.Time(sec=0, nanosec=0), "resolution": grid.resolution, "width": grid.shape[1],
              "height": grid.shape[0], "origin": self.Pose(position=self.Point(x=ox, y=oy, z=0.0),
                                                            orientation=self.Quat(x=0.0, y=0.0, z=math.sin(yaw / 2), w=math.cos(yaw / 2)))}
        info = T["nav_msgs/msg/MapMetaData"](**kw)
        return T["nav_msgs/msg/OccupancyGrid"](header=self.header(ns), info=info, data=data.ravel())


def write_bag(path: Path, kind: str, messages: list[tuple[str, str, int, object]], ros1: bool) -> Path:
    """messages: (topic, msgtype, log ns, message) in time order; kind 'sqlite3', 'mcap' or 'ros1'."""
    ts = typestore(ros1)
    if ros1:
        w = Writer1(path)
    else:
        w = Writer2(path, version=9, storage_plugin=StoragePlugin.SQLITE3 if kind == "sqlite3" else StoragePlugin.MCAP)
    conns = {}
    with w:
        for topic, msgtype, ns, msg in messages:
            if topic not in conns:
                conns[topic] = w.add_connection(topic, msgtype, typestore=ts)
            data = ts.serialize_ros1(msg, msgtype) if ros1 else ts.serialize_cdr(msg, msgtype)
            w.write(conns[topic], ns, data)
    return path


def ns_of(t: float) -> int:
    return DAY0_NS + round(t * 1e9)


def sim_messages(sim: Path, m: Msgs, pose_kind: str = "stamped", robots: str = "odometry", with_map: bool = False):
    poses, _ = read_poses(sim / "poses.csv")
    track, _ = read_robots(sim / "robots.jsonl")
    msgs = []
    if with_map:
        msgs.append(("/map", "nav_msgs/msg/OccupancyGrid", DAY0_NS, m.occupancy(DAY0_NS, load_map("lab").grid)))
    for t, pts, ids in zip(track.times, track.frames, track.ids):
        ns = ns_of(float(t))
        if robots == "odometry":
            for rid, (x, y) in zip(ids, pts):
                msgs.append((f"/{rid}/odom", "nav_msgs/msg/Odometry", ns, m.odometry(ns, float(x), float(y))))
        else:
            msgs.append(("/robots", "geometry_msgs/msg/PoseArray", ns, m.pose_array(ns, [(float(x), float(y)) for x, y in pts])))
    for t, x, y, th in poses.rows():
        ns = ns_of(t)
        if pose_kind == "stamped":
            msgs.append(("/worker/pose", "geometry_msgs/msg/PoseStamped", ns, m.pose_stamped(ns, x, y, th)))
        else:
            msgs.append(("/worker/pose", "geometry_msgs/msg/PoseWithCovarianceStamped", ns, m.pose_cov(ns, x, y, th)))
    msgs.sort(key=lambda e: e[2])  # the bag's log order; a frame's robots before the pose at its time
    return msgs, track


@pytest.mark.parametrize("kind,pose_kind,robots", [
    ("sqlite3", "stamped", "odometry"),
    ("mcap", "covariance", "posearray"),
    ("ros1", "stamped", "posearray"),
])
def test_bag_estimates_equal_csv(sim, reference, tmp_path, kind, pose_kind, robots):
    ros1 = kind == "ros1"
    m = Msgs(typestore(ros1), ros1)
    msgs, track = sim_messages(sim, m, pose_kind, robots)
    bag = write_bag(tmp_path / ("run.bag" if ros1 else "run"), kind, msgs, ros1)
    topics = ["--robots-topic", "/robots"] if robots == "posearray" else \
        [a for rid in track.ids[0] for a in ("--robots-topic", f"/{rid}/odom")]
    out = tmp_path / "bag.csv"
    assert main(["estimate", "--map", "lab", "--goals", str(sim / "goals.yaml"), "--bag", str(bag),
                 "--pose-topic", "/worker/pose", *topics, "-o", str(out)]) == 0
    got = read_csv(out)
    assert_same_csv(got, reference)
    # the times: seconds since UTC midnight of the first pose's day (stamps from 2026-12-15), as the CSV's
    np.testing.assert_array_equal(got[1][:, 0], reference[1][:, 0])


@pytest.mark.parametrize("kind", ["mcap", "ros1"])
def test_bag_map_topic_equals_map_file(sim, reference, tmp_path, kind):
    ros1 = kind == "ros1"
    m = Msgs(typestore(ros1), ros1)
    msgs, track = sim_messages(sim, m, "stamped", "posearray", with_map=True)
    bag = write_bag(tmp_path / ("m.bag" if ros1 else "m"), kind, msgs, ros1)
    out = tmp_path / "bag.csv"
    assert main(["estimate", "--goals", str(sim / "goals.yaml"), "--bag", str(bag), "--pose-topic", "/worker/pose",
                 "--robots-topic", "/robots", "--map-topic", "/map", "-o", str(out)]) == 0
    assert_same_csv(read_csv(out), reference)
    data = read_bag(bag, "/worker/pose", ["/robots"], "/map")
    lab = load_map("lab").grid
    assert np.array_equal(data.grid.free, lab.free) and data.grid.resolution == lab.resolution
    assert data.grid.origin == lab.origin


def test_occupancy_grid_thresholds_and_yaw():
    """ROS map file rules: below 19.6 % free, above 65 % occupied, between and -1 unknown."""
    m = Msgs(typestore(False), False)

    class G:
        shape = (2, 3)
        origin = (1.0, 2.0, math.pi / 2)
        resolution = 0.05
        free = np.ones((2, 3), bool)
        unknown = None

    msg = m.occupancy(0, G())
    msg.data[:] = np.array([0, 19, 20, 65, 66, -1], dtype=np.int8)
    g = occupancy_grid_from_msg(msg, "t")
    assert g.free.tolist() == [[True, True, False], [False, False, False]]
    assert g.unknown.tolist() == [[False, False, True], [True, False, True]]
    assert g.resolution == 0.05 and g.origin[:2] == (1.0, 2.0) and g.origin[2] == pytest.approx(math.pi / 2, abs=1e-12)


def test_bag_people_one_estimator_per_person(sim, tmp_path):
    """people_msgs/People with two people: one estimate file each, equal to that person's CSV."""
    m = Msgs(typestore(False), False)
    poses, _ = read_poses(sim / "poses.csv")
    msgs = []
    n = len(poses)
    for i, (t, x, y, _th) in enumerate(poses.rows()):
        j = n - 1 - i  # "bob" walks the same path backwards in time
        msgs.append(("/people", "people_msgs/msg/People", ns_of(t),
                     m.people(ns_of(t), [("alice", x, y), ("bob", float(poses.x[j]), float(poses.y[j]))])))
    bag = write_bag(tmp_path / "ppl", "mcap", msgs, False)
    out = tmp_path / "est.csv"
    assert main(["estimate", "--map", "lab", "--goals", str(sim / "goals.yaml"), "--bag", str(bag),
                 "--pose-topic", "/people", "-o", str(out)]) == 0
    for name, xs, ys in (("alice", poses.x, poses.y), ("bob", poses.x[::-1], poses.y[::-1])):
        csv_in = tmp_path / f"{name}.csv"
        csv_in.write_text("t,x,y\n" + "".join(f"{float(t)!r},{float(x)!r},{float(y)!r}\n" for t, x, y in zip(poses.t, xs, ys)))
        ref = tmp_path / f"ref-{name}.csv"
        assert main(["estimate", "--map", "lab", "--goals", str(sim / "goals.yaml"), "--poses", str(csv_in), "-o", str(ref)]) == 0
        assert_same_csv(read_csv(tmp_path / f"est-{name}.csv"), read_csv(ref))


def test_bag_errors_one_line(sim, tmp_path, capsys):
    m = Msgs(typestore(False), False)
    msgs, _ = sim_messages(sim, m, "stamped", "posearray")
    bag = write_bag(tmp_path / "b", "mcap", msgs[:50], False)
    (tmp_path / "junk.bag").write_bytes(b"#ROSBAG V2.0\n" + bytes(range(256)) * 4)
    (tmp_path / "junkdir").mkdir()
    base = ["estimate", "--map", "lab", "--goals", str(sim / "goals.yaml"), "-o", str(tmp_path / "o.csv")]
    cases = [
        (["--bag", str(bag), "--pose-topic", "/nothing"], "no topic '/nothing' for the worker poses (topics: /robots"),
        (["--bag", str(bag), "--pose-topic", "/robots"], "topic '/robots' holds geometry_msgs/PoseArray; the worker poses must be"),
        (["--bag", str(bag), "--pose-topic", "/worker/pose", "--robots-topic", "/x"], "no topic '/x' for the robots"),
        (["--bag", str(bag), "--pose-topic", "/worker/pose", "--robots-topic", "/robots", "--map-topic", "/robots"], "--map or --map-topic, not both"),
        (["--bag", str(tmp_path / "junk.bag"), "--pose-topic", "/p"], "cannot read bag"),
        (["--bag", str(tmp_path / "junkdir"), "--pose-topic", "/p"], "cannot read bag"),
        (["--bag", str(tmp_path / "absent"), "--pose-topic", "/p"], "no such bag"),
        (["--bag", str(bag)], "--pose-topic is required with --bag"),
        (["--bag", str(bag), "--pose-topic", "/worker/pose", "--poses", str(sim / "poses.csv")], "--bag replaces --poses"),
        ([], "give --poses POSES.csv or --bag"),
    ]
    for extra, text in cases:
        capsys.readouterr()
        rc = main(base + extra)
        err = capsys.readouterr().err
        lines = err.strip().splitlines()
        assert rc == 2, (extra, err)
        assert len(lines) == 1 and lines[0].startswith("aislemind: error: ") and text in lines[0], (extra, err)
    # without --map: the map topic's type is checked; no map at all is an error
    capsys.readouterr()
    rc = main(["estimate", "--goals", str(sim / "goals.yaml"), "-o", str(tmp_path / "o.csv"), "--bag", str(bag),
               "--pose-topic", "/worker/pose", "--map-topic", "/robots"])
    assert rc == 2 and "the map must be one of nav_msgs/OccupancyGrid" in capsys.readouterr().err
    rc = main(["estimate", "--goals", str(sim / "goals.yaml"), "-o", str(tmp_path / "o.csv"), "--bag", str(bag),
               "--pose-topic", "/worker/pose"])
    assert rc == 2 and "no floorplan" in capsys.readouterr().err


def test_bag_robot_track_from_odometry_topics(tmp_path):
    """One robot per odometry topic: the fleet after each message, same-time messages one frame."""
    m = Msgs(typestore(False), False)
    msgs = [
        ("/a/odom", "nav_msgs/msg/Odometry", ns_of(0.0), m.odometry(ns_of(0.0), 1.0, 1.0)),
        ("/b/odom", "nav_msgs/msg/Odometry", ns_of(0.0), m.odometry(ns_of(0.0), 5.0, 5.0)),
        ("/w", "geometry_msgs/msg/PoseStamped", ns_of(0.05), m.pose_stamped(ns_of(0.05), 2.0, 2.0, 0.0)),
        ("/a/odom", "nav_msgs/msg/Odometry", ns_of(0.5), m.odometry(ns_of(0.5), 1.5, 1.0)),
    ]
    bag = write_bag(tmp_path / "o", "sqlite3", msgs, False)
    d = read_bag(bag, "/w", ["/a/odom", "/b/odom"])
    assert d.robots.times.tolist() == [0.0, 0.5]
    assert d.robots.ids == (("a/odom", "b/odom"), ("a/odom", "b/odom"))
    assert d.robots.frames[1].tolist() == [[1.5, 1.0], [5.0, 5.0]]
    assert d.workers["w"].t.tolist() == [0.05] and d.origin_ns == DAY0_NS
    json.dumps(d.workers["w"].x.tolist())


def test_bag_map_too_large_is_refused_before_building(sim, tmp_path, capsys):
    m = Msgs(typestore(False), False)
    msgs, _ = sim_messages(sim, m, "stamped", "posearray", with_map=True)
    bag = write_bag(tmp_path / "big", "mcap", msgs[:40], False)
    rc = main(["estimate", "--goals", str(sim / "goals.yaml"), "--bag", str(bag), "--pose-topic", "/worker/pose",
               "--map-topic", "/map", "--max-cells", "1000", "-o", str(tmp_path / "o.csv")])
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 2 and len(err) == 1 and "the limit is 1000 cells" in err[0]
