"""The committed stubs in tworotor_client/_pb must match the protos: regenerated into a temp dir
with the pinned grpcio-tools (the dev extra installs it) and compared byte for byte. Never
skipped: without that grpcio-tools the test fails and says how to install it."""
from __future__ import annotations

import sys
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent))
import gen_stubs  # noqa: E402


def test_the_pinned_grpcio_tools_is_installed():
    have = gen_stubs.installed_tools_version()
    assert have == gen_stubs.GRPC_TOOLS_VERSION, (
        f"grpcio-tools {have} is installed; the stubs are made with {gen_stubs.GRPC_TOOLS_VERSION}: "
        "pip install './clients/python[dev]'"
    )


def test_committed_stubs_are_fresh(tmp_path):
    out = tmp_path / "_pb"
    gen_stubs.generate(out)
    diff = gen_stubs.diff_trees(gen_stubs.PACKAGE_DIR / "_pb", out)
    assert not diff, "stale stubs; run clients/python/gen_stubs.py:\n" + "".join(diff[:80])


def test_the_check_sees_a_stale_stub(tmp_path):
    # The comparison itself: one message more in a proto makes it fail.
    protos = tmp_path / "proto"
    src = gen_stubs.DEFAULT_PROTO_ROOT / gen_stubs.PROTO_PACKAGE_DIR
    dst = protos / gen_stubs.PROTO_PACKAGE_DIR
    dst.mkdir(parents=True)
    for p in src.glob("*.proto"):
        text = p.read_text()
        if p.name == "telemetry.proto":
            text += "\nmessage StaleCheck { double x = 1; }\n"
        (dst / p.name).write_text(text)
    gen_stubs.generate(tmp_path / "_pb", protos)
    diff = gen_stubs.diff_trees(gen_stubs.PACKAGE_DIR / "_pb", tmp_path / "_pb")
    assert any("telemetry_pb2" in line for line in diff)


def test_new_proto_fields_are_in_the_stubs():
    from tworotor_client._pb.tworotor.v1 import session_pb2, telemetry_pb2

    fields = telemetry_pb2.TelemetrySample.DESCRIPTOR.fields_by_name
    assert {"rig_healthy", "link_rtt_us", "wall_time_unix_ns"} <= set(fields)
    assert "link" in session_pb2.Status.DESCRIPTOR.fields_by_name


def test_imports_are_package_relative():
    for p in (gen_stubs.PACKAGE_DIR / "_pb").rglob("*.py*"):
        text = p.read_text()
        assert "\nfrom tworotor.v1 import" not in text and "\nimport tworotor" not in text, p


def test_stubs_import_and_names():
    from tworotor_client._pb.tworotor.v1 import common_pb2, session_pb2_grpc

    assert common_pb2.DESCRIPTOR.name == "tworotor/v1/common.proto"
    assert common_pb2.Empty.__module__ == "tworotor_client._pb.tworotor.v1.common_pb2"
    assert hasattr(session_pb2_grpc, "SessionStub")
