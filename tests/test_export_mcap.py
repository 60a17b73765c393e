"""MCAP / ROS 2 export (extra ``nftsm[ros]``): read the file back with the ``mcap`` reader and
``mcap_ros2`` decoder, decode every message and compare it with the Result it came from."""

from __future__ import annotations

import dataclasses
import importlib
import math
import os
import re
import sys
import tomllib
from collections import defaultdict

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

pytest.importorskip("mcap_ros2")

from mcap.reader import NonSeekingReader, make_reader  # noqa: E402
from mcap_ros2.decoder import DecoderFactory  # noqa: E402

from nftsm.outputs import mcap as em  # noqa: E402
from nftsm.outputs.mcap import ExportSummary, export_mcap  # noqa: E402
from nftsm.scenario.schema import load_scenario  # noqa: E402

TOL = 1e-12
EVERY = 10


@pytest.fixture(scope="module")
def result():
    """A 2 s paper-sine run: 2001 samples at 1 kHz."""
    from nftsm.simulation.single import simulate

    return simulate("paper-sine", {"simulation.duration": 2.0})


@pytest.fixture(scope="module")
def exported(result, tmp_path_factory):
    """Export with ``every=10``; decode every message (CRCs checked) into per-topic lists."""
    path = tmp_path_factory.mktemp("mcap") / "run.mcap"
    summary = export_mcap(result, path, every=EVERY)
    messages = defaultdict(list)
    with open(path, "rb") as handle:
        reader = NonSeekingReader(handle, validate_crcs=True, decoder_factories=[DecoderFactory()])
        for schema, channel, message, decoded in reader.iter_decoded_messages(log_time_order=False):
            messages[channel.topic].append((schema, channel, message, decoded))
    return path, summary, dict(messages)


def _idx(result, every=EVERY):
    return np.arange(0, result.t.size, every)


def _ns(t):
    return int(np.rint(t * 1e9))


def _yaw(q):
    return 2.0 * math.atan2(q.z, q.w)


def _angle_error(a, b):
    return abs(math.remainder(a - b, 2.0 * math.pi))


def _stamp_ns(stamp):
    return stamp.sec * 1_000_000_000 + stamp.nanosec


# --- counts, schemas, channels ------------------------------------------------------------------


def test_message_counts_per_topic_match_every_and_summary(result, exported):
    path, summary, messages = exported
    n = len(range(0, result.t.size, EVERY))
    expected = {topic: (1 if topic == em.TOPIC_REFERENCE_PATH else n) for topic in em.TOPIC_TYPES}
    assert {topic: len(items) for topic, items in messages.items()} == expected
    assert dict(summary.messages) == expected
    assert summary.samples == n == 201
    assert summary.every == EVERY
    assert summary.total_messages == 6 * n + 1
    assert summary.path == path
    assert summary.bytes == path.stat().st_size > 0
    assert summary.seconds > 0.0


@pytest.mark.parametrize("every", [1, 3, 2000, 2001, 5000])
def test_counts_for_other_decimations(result, tmp_path, every):
    path = tmp_path / "run.mcap"
    summary = export_mcap(result, path, every=every)
    n = len(range(0, result.t.size, every))
    with open(path, "rb") as handle:
        reader = make_reader(handle)
        stats = reader.get_summary().statistics
        channels = reader.get_summary().channels
    counts = {channels[cid].topic: count for cid, count in stats.channel_message_counts.items()}
    expected = {topic: (1 if topic == em.TOPIC_REFERENCE_PATH else n) for topic in em.TOPIC_TYPES}
    assert counts == expected == dict(summary.messages)
    assert stats.message_end_time == _ns(result.t[(n - 1) * every])


def test_schemas_are_ros2msg_with_complete_definitions(exported):
    path, _, messages = exported
    for topic, items in messages.items():
        schema, channel, _, _ = items[0]
        assert schema.name == em.TOPIC_TYPES[topic]
        assert schema.encoding == "ros2msg"
        assert channel.message_encoding == "cdr"
        assert schema.data.decode() == em.SCHEMAS[schema.name]
    with open(path, "rb") as handle:
        header = make_reader(handle).get_header()
    assert header.profile == "ros2"


def test_definitions_are_concatenated_like_rosbag2():
    odom = em.ODOMETRY_DEFINITION
    assert odom.startswith(em.MSG_FILES["nav_msgs/msg/Odometry"])
    separator = "\n" + "=" * 80 + "\nMSG: "
    deps = re.findall(r"^MSG: (\S+)$", odom, flags=re.M)
    assert deps == [
        "geometry_msgs/PoseWithCovariance",
        "geometry_msgs/Pose",
        "geometry_msgs/Point",
        "geometry_msgs/Quaternion",
        "geometry_msgs/TwistWithCovariance",
        "geometry_msgs/Twist",
        "geometry_msgs/Vector3",
        "std_msgs/Header",
        "builtin_interfaces/Time",
    ]
    assert odom.count(separator) == len(deps)
    assert "int32 sec\n" in odom and "uint32 nanosec\n" in odom  # ROS 2 Time, not ROS 1 `time`
    tf_deps = re.findall(r"^MSG: (\S+)$", em.TF_MESSAGE_DEFINITION, flags=re.M)
    assert tf_deps[0] == "geometry_msgs/TransformStamped" and "builtin_interfaces/Time" in tf_deps
    assert re.findall(r"^MSG: (\S+)$", em.TWIST_DEFINITION, flags=re.M) == ["geometry_msgs/Vector3"]
    for text in em.SCHEMAS.values():  # each dependency once
        found = re.findall(r"^MSG: (\S+)$", text, flags=re.M)
        assert len(found) == len(set(found))


# --- values ------------------------------------------------------------------------------------


def _check_odometry(items, result, child, names):
    xs, ys, thetas, vs, ws = (result[name] for name in names)
    for (_, _, message, odom), k in zip(items, _idx(result), strict=True):
        ns = _ns(result.t[k])
        assert message.log_time == message.publish_time == _stamp_ns(odom.header.stamp) == ns
        assert odom.header.frame_id == "map" and odom.child_frame_id == child
        p, q = odom.pose.pose.position, odom.pose.pose.orientation
        assert abs(p.x - xs[k]) <= TOL and abs(p.y - ys[k]) <= TOL and p.z == 0.0
        assert q.x == 0.0 and q.y == 0.0
        assert abs(math.hypot(q.z, q.w) - 1.0) <= TOL
        assert _angle_error(_yaw(q), thetas[k]) <= TOL
        lin, ang = odom.twist.twist.linear, odom.twist.twist.angular
        assert abs(lin.x - vs[k]) <= TOL and abs(ang.z - ws[k]) <= TOL
        assert lin.y == lin.z == ang.x == ang.y == 0.0
        assert len(odom.pose.covariance) == len(odom.twist.covariance) == 36


def test_robot_odometry_values(result, exported):
    _check_odometry(exported[2][em.TOPIC_ROBOT_ODOM], result, "base_link", ("x", "y", "theta", "v", "w"))


def test_reference_odometry_values(result, exported):
    _check_odometry(exported[2][em.TOPIC_REFERENCE_ODOM], result, "reference", ("x_r", "y_r", "theta_r", "v_r", "w_r"))


def test_tf_is_map_to_base_link_at_each_sample(result, exported):
    for (_, _, message, tf), k in zip(exported[2][em.TOPIC_TF], _idx(result), strict=True):
        (transform,) = tf.transforms
        assert transform.header.frame_id == "map" and transform.child_frame_id == "base_link"
        assert message.log_time == _stamp_ns(transform.header.stamp) == _ns(result.t[k])
        tr, q = transform.transform.translation, transform.transform.rotation
        assert abs(tr.x - result["x"][k]) <= TOL and abs(tr.y - result["y"][k]) <= TOL and tr.z == 0.0
        assert _angle_error(_yaw(q), result["theta"][k]) <= TOL


def test_commanded_twist_values(result, exported):
    for (_, _, message, twist), k in zip(exported[2][em.TOPIC_CMD_VEL], _idx(result), strict=True):
        assert message.log_time == message.publish_time == _ns(result.t[k])
        assert abs(twist.linear.x - result["v_c"][k]) <= TOL
        assert abs(twist.angular.z - result["w_c"][k]) <= TOL
        assert twist.linear.y == twist.linear.z == twist.angular.x == twist.angular.y == 0.0


def test_wheel_torques_joint_state(result, exported):
    for (_, _, message, joints), k in zip(exported[2][em.TOPIC_WHEEL_TORQUES], _idx(result), strict=True):
        assert message.log_time == _stamp_ns(joints.header.stamp) == _ns(result.t[k])
        assert list(joints.name) == ["wheel_1", "wheel_2"]
        assert len(joints.position) == 0 and len(joints.velocity) == 0
        assert abs(joints.effort[0] - result["tau1"][k]) <= TOL
        assert abs(joints.effort[1] - result["tau2"][k]) <= TOL


def test_tracking_errors_multiarray(result, exported):
    for (_, _, message, errors), k in zip(exported[2][em.TOPIC_TRACKING_ERRORS], _idx(result), strict=True):
        assert message.log_time == _ns(result.t[k])
        (dim,) = errors.layout.dim
        assert dim.label == "x_e,y_e,theta_e,e1,e2" and dim.size == dim.stride == 5
        assert errors.layout.data_offset == 0
        expected = [result[name][k] for name in ("x_e", "y_e", "theta_e", "e1", "e2")]
        assert np.max(np.abs(np.asarray(errors.data) - expected)) <= TOL


def test_reference_path_published_once_at_t0(result, exported):
    ((_, _, message, path),) = exported[2][em.TOPIC_REFERENCE_PATH]
    assert message.log_time == 0 and _stamp_ns(path.header.stamp) == 0
    assert path.header.frame_id == "map"
    n = result.t.size  # 2001 > MAX_PATH_POSES: decimated, ends kept
    assert len(path.poses) == min(n, em.MAX_PATH_POSES) == 2000
    stamps = [_stamp_ns(pose.header.stamp) for pose in path.poses]
    assert stamps[0] == 0 and stamps[-1] == _ns(result.t[-1]) and stamps == sorted(set(stamps))
    by_ns = {_ns(t): k for k, t in enumerate(result.t)}
    for pose, ns in zip(path.poses, stamps):
        k = by_ns[ns]
        assert pose.header.frame_id == "map"
        p, q = pose.pose.position, pose.pose.orientation
        assert abs(p.x - result["x_r"][k]) <= TOL and abs(p.y - result["y_r"][k]) <= TOL
        assert _angle_error(_yaw(q), result["theta_r"][k]) <= TOL


def test_log_times_are_simulation_time_and_non_decreasing(result, exported):
    path = exported[0]
    with open(path, "rb") as handle:
        log_times = [m.log_time for _, _, m in make_reader(handle).iter_messages(log_time_order=False)]
    assert log_times == sorted(log_times)
    assert log_times[0] == 0 and log_times[-1] == _ns(result.t[_idx(result)[-1]])
    dt_ns = round(result.scenario.simulation.dt * 1e9)
    assert dt_ns == 1_000_000  # 1 kHz grid
    robot = [m.log_time for _, _, m, _ in exported[2][em.TOPIC_ROBOT_ODOM]]
    assert robot == [k * dt_ns for k in _idx(result)]  # sample k at k ms after the epoch 0


# --- metadata ------------------------------------------------------------------------------------


def test_metadata_record(result, exported, tmp_path):
    with open(exported[0], "rb") as handle:
        records = list(make_reader(handle).iter_metadata())
    (record,) = records
    assert record.name == "nftsm"
    meta = record.metadata
    assert meta["scenario_name"] == result.scenario.name
    assert meta["scenario_toml"] == result.scenario.to_toml()
    tomllib.loads(meta["scenario_toml"])
    (tmp_path / "scenario.toml").write_text(meta["scenario_toml"])
    assert load_scenario(tmp_path / "scenario.toml") == result.scenario
    for package in ("nftsm", "numpy", "mcap", "mcap-ros2-support", "python"):
        assert meta[f"version.{package}"] and meta[f"version.{package}"] != "unknown"
    assert meta["every"] == str(EVERY) and meta["samples"] == "201"
    assert "round(t * 1e9) ns" in meta["time_base"]


# --- the CDR templates ----------------------------------------------------------------------------

_ODD_NUMBERS = st.one_of(st.floats(allow_nan=True, allow_infinity=True), st.sampled_from([0.0, -0.0, 5e-324, -1.2345678901234567e-301]))


@settings(max_examples=60, deadline=None)
@given(st.lists(st.tuples(st.integers(0, 2**31 - 1), st.integers(0, 999_999_999), _ODD_NUMBERS, _ODD_NUMBERS), min_size=1, max_size=5))
def test_a_template_encodes_each_message_as_the_library_does(rows):
    """Template bytes against mcap-ros2-support's own encoding of the same message, number by number."""
    from mcap_ros2.writer import Writer

    def build(sec, nanosec, tau1, tau2):
        return {"header": {"stamp": {"sec": sec, "nanosec": nanosec}, "frame_id": ""}, "name": list(em.WHEEL_NAMES),
                "position": [], "velocity": [], "effort": [tau1, tau2]}

    encode = em._encoder(Writer, "sensor_msgs/msg/JointState")
    template = em._Template(encode, build, ("<i4", "<u4", "<f8", "<f8"))
    columns = [np.array(column) for column in zip(*rows)]
    assert template.messages(*columns) == [encode(build(*row)) for row in rows]


def test_the_exported_messages_are_those_the_library_would_encode(result, exported):
    """Every 50th message of two topics, decoded and encoded again by mcap-ros2-support, gives the same bytes."""
    from mcap_ros2.writer import Writer

    messages = exported[2]
    checked = 0
    for topic in (em.TOPIC_ROBOT_ODOM, em.TOPIC_TF):
        encode = em._encoder(Writer, em.TOPIC_TYPES[topic])
        for _, _, message, decoded in messages[topic][::50]:
            assert encode(_as_dict(decoded)) == message.data, topic
            checked += 1
    assert checked == 2 * len(result.t[::EVERY][::50])


def _as_dict(decoded):
    """A decoded ROS 2 message (``mcap_ros2``'s dynamic objects) as nested dicts and lists."""
    if isinstance(decoded, list):
        return [_as_dict(item) for item in decoded]
    if hasattr(decoded, "__slots__"):
        return {name: _as_dict(getattr(decoded, name)) for name in decoded.__slots__}
    return decoded


# --- atomic writing -----------------------------------------------------------------------------


def test_no_temporary_file_left_and_normal_permissions(result, tmp_path):
    target = tmp_path / "out" / "run.mcap"  # folder created
    export_mcap(result, target, every=100)
    assert os.listdir(target.parent) == ["run.mcap"]
    umask = os.umask(0)
    os.umask(umask)
    assert target.stat().st_mode & 0o777 == 0o666 & ~umask


def test_failing_write_leaves_no_partial_target(result, tmp_path):
    broken = dataclasses.replace(result, signals={k: v for k, v in result.signals.items() if k != "tau1"})
    target = tmp_path / "run.mcap"
    with pytest.raises(KeyError, match="tau1"):
        export_mcap(broken, target)  # fails after the schemas and /reference/path are written
    assert os.listdir(tmp_path) == []


def test_a_time_past_what_a_stamp_holds_is_refused_not_wrapped(result, tmp_path):
    late = dataclasses.replace(result, signals={**result.signals, "t": result.t + 2.0**31})
    with pytest.raises(ValueError, match=re.escape("a ROS 2 stamp holds at most 2**31 - 1 s")):
        export_mcap(late, tmp_path / "run.mcap")
    assert os.listdir(tmp_path) == []


def test_failing_write_keeps_the_previous_file(result, tmp_path, monkeypatch):
    from mcap.writer import Writer

    target = tmp_path / "run.mcap"
    target.write_bytes(b"previous")
    original = Writer.add_message
    calls = 0

    def fail_late(self, *args, **kwargs):  # fail in the middle of the message loop
        nonlocal calls
        calls += 1
        if calls > 500:
            raise RuntimeError("disk on fire")
        return original(self, *args, **kwargs)

    monkeypatch.setattr(Writer, "add_message", fail_late)
    with pytest.raises(RuntimeError, match="disk on fire"):
        export_mcap(result, target)
    assert calls == 501
    assert target.read_bytes() == b"previous"
    assert os.listdir(tmp_path) == ["run.mcap"]


def test_failing_rename_removes_the_temporary_file(result, tmp_path, monkeypatch):
    def refuse(src, dst):
        raise OSError("rename refused")

    monkeypatch.setattr(em.os, "replace", refuse)
    with pytest.raises(OSError, match="rename refused"):
        export_mcap(result, tmp_path / "run.mcap", every=100)
    assert os.listdir(tmp_path) == []


# --- arguments, summary, optional dependency ---------------------------------------------------


@pytest.mark.parametrize("every", [0, -1, 1.5, True, "10"])
def test_bad_every_is_rejected(result, tmp_path, every):
    with pytest.raises(ValueError, match="every must be a positive integer"):
        export_mcap(result, tmp_path / "run.mcap", every=every)
    assert os.listdir(tmp_path) == []


def test_summary_is_frozen(exported):
    summary = exported[1]
    assert isinstance(summary, ExportSummary)
    with pytest.raises(dataclasses.FrozenInstanceError):
        summary.bytes = 0
    with pytest.raises(TypeError):
        summary.messages["/tf"] = 0


def _hide_mcap(monkeypatch):
    for name in list(sys.modules):
        if name == "mcap" or name.startswith(("mcap.", "mcap_ros2")):
            monkeypatch.setitem(sys.modules, name, None)
    for name in ("mcap", "mcap_ros2", "mcap_ros2.writer"):
        monkeypatch.setitem(sys.modules, name, None)  # import of a None entry raises ImportError


def test_clear_error_when_mcap_is_missing(result, tmp_path, monkeypatch):
    _hide_mcap(monkeypatch)
    with pytest.raises(ImportError, match=re.escape("MCAP export needs the optional extra: pip install 'nftsm[ros]'")):
        export_mcap(result, tmp_path / "run.mcap")
    assert os.listdir(tmp_path) == []


def test_module_imports_without_mcap(monkeypatch):
    import nftsm

    _hide_mcap(monkeypatch)
    monkeypatch.setattr(nftsm.outputs, "mcap", em)  # restored after the fresh import below
    monkeypatch.delitem(sys.modules, "nftsm.outputs.mcap")
    module = importlib.import_module("nftsm.outputs.mcap")
    assert module.SCHEMAS["nav_msgs/msg/Odometry"] == em.ODOMETRY_DEFINITION
