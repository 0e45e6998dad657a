"""The Nav2 interfaces (nav2_msgs, tf2_msgs) are Jazzy's, field for field: their RIHS01 type
hashes equal the ones computed from the upstream definitions.

The pip route builds them from ``interfaces/`` (``interfaces/build.py``, run by
``scripts/env.sh``); an apt install of ROS has the real packages. Either way, the generated
``share/<pkg>/<kind>/<Type>.json`` and the hash that the compiled type support announces on the
wire must equal these values.

Recorded from the upstream files with rosidl's own tools (rosidl_adapter's .action/.srv/.msg ->
.idl conversion, then ``rosidl_generator_type_description.generate_type_hash``, the generator
that ``rosidl_generate_interfaces`` runs; dependencies: common_interfaces 5.3.6 of Jazzy):

- ``nav2_msgs``: ros-navigation/navigation2, branch jazzy, commit
  f4108e5b1c2bce804a1aa0c7be6673a8eb4a1501 (nav2_msgs 1.3.13; the three files last changed in
  acea1ef2 and 459b74d5);
- ``tf2_msgs``: ros2/geometry2, branch jazzy, commit 646342c6164e837d69460e3d28e7a025396544f6
  (tf2_msgs 0.36.4). Other projects record the same TFMessage hash for Jazzy.
"""
from __future__ import annotations

import json
import os
import sys
from pathlib import Path

import pytest

NAV2_COMMIT = "f4108e5b1c2bce804a1aa0c7be6673a8eb4a1501"
GEOMETRY2_COMMIT = "646342c6164e837d69460e3d28e7a025396544f6"

#: type name -> RIHS01 hash, every type that the four definitions generate.
UPSTREAM_HASHES = {
    "nav2_msgs/action/ComputePathToPose":
        "RIHS01_b11d50c914791956069419b8f4ad441e3c66fcfbd9461f8e87110b77dc6febe9",
    "nav2_msgs/action/ComputePathToPose_Feedback":
        "RIHS01_65f211af92621424a97b9f54224f75c04e748d9b998115a39f6f03a684e01f1b",
    "nav2_msgs/action/ComputePathToPose_FeedbackMessage":
        "RIHS01_a086c8f040554ab5883b433bded128a1d1a732d21ca57596b7fdbe7ad2d0b64a",
    "nav2_msgs/action/ComputePathToPose_GetResult":
        "RIHS01_386ab12c2f62a441596ef1140b3beca654a957eaac87e769c10de01b0e28208f",
    "nav2_msgs/action/ComputePathToPose_GetResult_Event":
        "RIHS01_ce985eeed9162bddc8042de0c87d3d83ece12fb19b45ef45123879e5c0ec0a02",
    "nav2_msgs/action/ComputePathToPose_GetResult_Request":
        "RIHS01_4b6daec66100272fa48786b26682982c6de4166bd2b1a061e47ccd9a6bd7bbb1",
    "nav2_msgs/action/ComputePathToPose_GetResult_Response":
        "RIHS01_f278e880ee5e06bc9498152d76991cc90096b0265f1b1e1234baf23f395ce1d5",
    "nav2_msgs/action/ComputePathToPose_Goal":
        "RIHS01_9b2a136db06950716ad4a46b9d01bb628703cad155650c0b8233fb6a2f2783fa",
    "nav2_msgs/action/ComputePathToPose_Result":
        "RIHS01_7178b0d4da2f4d4243f3b95db1051384e4fdd2226a14518f04547b13cdfa0253",
    "nav2_msgs/action/ComputePathToPose_SendGoal":
        "RIHS01_e800806a220935f225495784663dfdd78b509335309a5127ed1112f6ce6b9dbc",
    "nav2_msgs/action/ComputePathToPose_SendGoal_Event":
        "RIHS01_ba2a385bc719b327e8554d8783ae1d9d7e03fc31fa38984517a9a6d3f2017ae1",
    "nav2_msgs/action/ComputePathToPose_SendGoal_Request":
        "RIHS01_7febfe253154b28fa86ff7badebe59ddfb79829c86485903efd19884a73e178e",
    "nav2_msgs/action/ComputePathToPose_SendGoal_Response":
        "RIHS01_5bf8211084a19dc1b677915e75d6752a72c1e0cf0b2beede2f49c578b7865e35",
    "nav2_msgs/action/ComputePathThroughPoses":
        "RIHS01_bb3cde2342f7eadfe65ed4dff5253edc37e44ae14a3fcee77272d7fef552440c",
    "nav2_msgs/action/ComputePathThroughPoses_Feedback":
        "RIHS01_ee7ba8f81f423e6137f20fcb93da27e9bb7166b7b3c07fedd2bce0ef23b5ff38",
    "nav2_msgs/action/ComputePathThroughPoses_FeedbackMessage":
        "RIHS01_b04e85195fb2c41edab60868657632fa95d11e9ae69792ca2a1df9de4fbc5521",
    "nav2_msgs/action/ComputePathThroughPoses_GetResult":
        "RIHS01_86b86db67d57ff222084ff1ac42e5357fdf8597973b36000e15e01ad43a9fdf7",
    "nav2_msgs/action/ComputePathThroughPoses_GetResult_Event":
        "RIHS01_9194ffd502c95ddfb64dc3ce39e77006dcb46dd24fb7c59b15e092f649c49dbd",
    "nav2_msgs/action/ComputePathThroughPoses_GetResult_Request":
        "RIHS01_b44d1f4a9e53c39840aa68d6539c0bd06b63f63c4a60bd554d2edf86aec4de9a",
    "nav2_msgs/action/ComputePathThroughPoses_GetResult_Response":
        "RIHS01_70d89be6b071711328338621fab174401490b8f0e347d359866a3aec8c33a327",
    "nav2_msgs/action/ComputePathThroughPoses_Goal":
        "RIHS01_ef05acd91e1bfc92608d564d649d666d8bd7ff84fdea0b5a006a1172320d2bae",
    "nav2_msgs/action/ComputePathThroughPoses_Result":
        "RIHS01_9b1b12c2ed2f27b2a8e4a657b944180b3ce4cdb6798f4d0eefd9a5b739f233a6",
    "nav2_msgs/action/ComputePathThroughPoses_SendGoal":
        "RIHS01_6aac5f4ea44b023b4c4685ee022298a76e8a1671f27ab488adf2ac4efecfca9d",
    "nav2_msgs/action/ComputePathThroughPoses_SendGoal_Event":
        "RIHS01_6c3255ec405e845faab70c4e99b4ab843f3edc846003c9cf443ea54c3bee9224",
    "nav2_msgs/action/ComputePathThroughPoses_SendGoal_Request":
        "RIHS01_dbdd127d3da1f01300f279d2484bf5a88d77cba10fceca88710bb0377efd1dc3",
    "nav2_msgs/action/ComputePathThroughPoses_SendGoal_Response":
        "RIHS01_c13064c3215ec29e84c0eda2f52e242423a7b92d713a9aa685746a2c598061ea",
    "nav2_msgs/srv/IsPathValid":
        "RIHS01_0949cf401a29b88bd6e2a8cd8c1df0ccd9374ca4e51557266eaab2b0a9db5778",
    "nav2_msgs/srv/IsPathValid_Event":
        "RIHS01_e8ab88d79614b7d7a6db3ebd510a4eaaaa532e8c84644d80b57627c637f2c3bb",
    "nav2_msgs/srv/IsPathValid_Request":
        "RIHS01_2581491c3b0e2c7caf695a54ae0f7006e420c495abd5b0355d2e79b5b2168888",
    "nav2_msgs/srv/IsPathValid_Response":
        "RIHS01_78b00a94704f89bf991a34b153b18c2a80b3ef2138ce89113e13e1de9c2b22c7",
    "tf2_msgs/msg/TFMessage":
        "RIHS01_e369d0f05a23ae52508854b66f6aa0437f3449d652e8cbf22d5abe85d020f087",
}

#: (package, kind, type) of each definition file, with the JSON rosidl generates for it.
DEFINITIONS = [("nav2_msgs", "action", "ComputePathToPose"),
               ("nav2_msgs", "action", "ComputePathThroughPoses"),
               ("nav2_msgs", "srv", "IsPathValid"),
               ("tf2_msgs", "msg", "TFMessage")]


def _not_available_reason() -> str:
    status = Path(sys.prefix) / ".interfaces-status"
    said = status.read_text().strip() if status.is_file() else "no build recorded"
    return f"nav2_msgs / tf2_msgs are not installed here ({said})"


def _require_interfaces() -> None:
    """Skips when the build could not run here (no compiler or Python headers), fails when it
    was tried and failed: a broken build must not pass as a skip."""
    try:
        import nav2_msgs.action  # noqa: F401
        import tf2_msgs.msg  # noqa: F401
    except ImportError:
        reason = _not_available_reason()
        if "failed" in reason:
            pytest.fail(reason)
        pytest.skip(reason)


def _share_dir(pkg: str) -> Path:
    for prefix in [sys.prefix, *os.environ.get("AMENT_PREFIX_PATH", "").split(os.pathsep)]:
        if prefix and (Path(prefix) / "share" / pkg / "package.xml").is_file():
            return Path(prefix) / "share" / pkg
    pytest.fail(f"{pkg} imports but has no share/{pkg}/package.xml in {sys.prefix} or "
                "AMENT_PREFIX_PATH")


def test_upstream_table_covers_every_type_of_the_definitions():
    """The literals above are complete: each action gives 13 types, a service 4, a message 1."""
    per_kind = {"action": 13, "srv": 4, "msg": 1}
    assert len(UPSTREAM_HASHES) == sum(per_kind[kind] for _, kind, _ in DEFINITIONS)
    for pkg, kind, name in DEFINITIONS:
        assert f"{pkg}/{kind}/{name}" in UPSTREAM_HASHES


@pytest.mark.parametrize("pkg,kind,name", DEFINITIONS, ids=[d[2] for d in DEFINITIONS])
def test_generated_type_hashes_equal_upstream(pkg, kind, name):
    _require_interfaces()
    doc = json.loads((_share_dir(pkg) / kind / f"{name}.json").read_text())
    got = {h["type_name"]: h["hash_string"] for h in doc["type_hashes"]}
    ours = {t: h for t, h in got.items() if t.startswith(f"{pkg}/")}
    want = {t: h for t, h in UPSTREAM_HASHES.items() if t.startswith(f"{pkg}/{kind}/{name}")}
    assert ours == want, (NAV2_COMMIT if pkg == "nav2_msgs" else GEOMETRY2_COMMIT)


def test_constants_and_fields_are_nav2s():
    """The error codes a Nav2 behaviour tree reads, and the fields it fills."""
    _require_interfaces()
    from nav2_msgs.action import ComputePathThroughPoses, ComputePathToPose
    from nav2_msgs.srv import IsPathValid
    from tf2_msgs.msg import TFMessage

    names = ["NONE", "UNKNOWN", "INVALID_PLANNER", "TF_ERROR", "START_OUTSIDE_MAP",
             "GOAL_OUTSIDE_MAP", "START_OCCUPIED", "GOAL_OCCUPIED", "TIMEOUT", "NO_VALID_PATH"]
    for action, base in ((ComputePathToPose, 200), (ComputePathThroughPoses, 300)):
        codes = [getattr(action.Result, n) for n in names]
        assert codes == [0] + list(range(base, base + 9))
        assert set(action.Result.get_fields_and_field_types()) == {
            "path", "planning_time", "error_code", "error_msg"}
    assert ComputePathThroughPoses.Result.NO_VIAPOINTS_GIVEN == 309
    assert not hasattr(ComputePathToPose.Result, "NO_VIAPOINTS_GIVEN")
    assert ComputePathToPose.Goal.get_fields_and_field_types() == {
        "goal": "geometry_msgs/PoseStamped", "start": "geometry_msgs/PoseStamped",
        "planner_id": "string", "use_start": "boolean"}
    assert ComputePathThroughPoses.Goal.get_fields_and_field_types()["goals"] == \
        "sequence<geometry_msgs/PoseStamped>"
    assert IsPathValid.Request.get_fields_and_field_types() == {"path": "nav_msgs/Path"}
    assert IsPathValid.Response.get_fields_and_field_types() == {
        "is_valid": "boolean", "invalid_pose_indices": "sequence<int32>"}
    assert TFMessage.get_fields_and_field_types() == {
        "transforms": "sequence<geometry_msgs/TransformStamped>"}


def test_type_hash_on_the_wire_equals_upstream():
    """What the compiled type support announces to other nodes (the hash a real Nav2 or tf2 node
    matches against): publishers of /tf and of both actions' feedback topics."""
    _require_interfaces()
    import rclpy
    from rclpy.action import ActionServer

    from nav2_msgs.action import ComputePathThroughPoses, ComputePathToPose
    from tf2_msgs.msg import TFMessage

    rclpy.init()
    try:
        node = rclpy.create_node("interfaces_hash_probe")
        node.create_publisher(TFMessage, "/tf", 10)
        servers = [ActionServer(node, action, name, lambda goal: None)
                   for action, name in ((ComputePathToPose, "compute_path_to_pose"),
                                        (ComputePathThroughPoses, "compute_path_through_poses"))]
        for topic, type_name in (
                ("/tf", "tf2_msgs/msg/TFMessage"),
                ("/compute_path_to_pose/_action/feedback",
                 "nav2_msgs/action/ComputePathToPose_FeedbackMessage"),
                ("/compute_path_through_poses/_action/feedback",
                 "nav2_msgs/action/ComputePathThroughPoses_FeedbackMessage")):
            infos = [i for i in node.get_publishers_info_by_topic(topic)
                     if i.node_name == "interfaces_hash_probe"]
            assert len(infos) == 1, topic
            assert infos[0].topic_type == type_name
            assert str(infos[0].topic_type_hash) == UPSTREAM_HASHES[type_name]
        for server in servers:
            server.destroy()
        node.destroy_node()
    finally:
        rclpy.shutdown()
