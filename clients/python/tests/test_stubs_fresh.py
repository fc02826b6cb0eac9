"""The committed stubs in tworotor_client/_pb must match the protos (regenerated into a temp dir)."""
from __future__ import annotations

import importlib
import importlib.util
import re
import sys
from pathlib import Path

import pytest

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent))
import gen_stubs  # noqa: E402

pytest.importorskip("grpc_tools", reason="grpcio-tools is needed to regenerate the stubs")


def test_committed_stubs_are_fresh(tmp_path):
    out = tmp_path / "_pb"
    gen_stubs.generate(out)
    committed = gen_stubs.PACKAGE_DIR / "_pb"
    have = gen_stubs.installed_tools_version()
    if have == gen_stubs.GRPC_TOOLS_VERSION:
        diff = gen_stubs.diff_trees(committed, out)
        assert not diff, "stale stubs; run clients/python/gen_stubs.py:\n" + "".join(diff[:80])
        return
    # Another grpcio-tools formats the files differently: compare what they define instead.
    from google.protobuf import descriptor_pb2

    names = sorted(p.stem for p in (committed / "tworotor" / "v1").glob("*_pb2.py"))
    fresh_names = sorted(p.stem for p in (out / "tworotor" / "v1").glob("*_pb2.py"))
    assert names == fresh_names, "the set of proto files changed; run gen_stubs.py"
    for name in names:
        mod = importlib.import_module(f"tworotor_client._pb.tworotor.v1.{name}")
        committed_fd = descriptor_pb2.FileDescriptorProto.FromString(mod.DESCRIPTOR.serialized_pb)
        text = (out / "tworotor" / "v1" / f"{name}.py").read_text()
        start = text.index("AddSerializedFile(") + len("AddSerializedFile(")
        end = text.index(")\n", start)
        fresh_fd = descriptor_pb2.FileDescriptorProto.FromString(eval(text[start:end]))  # a bytes literal
        assert committed_fd == fresh_fd, f"{name}: the committed stub is stale; run gen_stubs.py"
        grpc_committed = (committed / "tworotor" / "v1" / f"{name}_grpc.py").read_text()
        grpc_fresh = (out / "tworotor" / "v1" / f"{name}_grpc.py").read_text()
        methods = lambda t: sorted(set(re.findall(r"'/tworotor\.v1\.\w+/\w+'", t)))  # noqa: E731
        assert methods(grpc_committed) == methods(grpc_fresh), f"{name}_grpc: stale; run gen_stubs.py"


def test_imports_are_package_relative():
    for p in (gen_stubs.PACKAGE_DIR / "_pb").rglob("*.py*"):
        text = p.read_text()
        assert "\nfrom tworotor.v1 import" not in text and "\nimport tworotor" not in text, p


def test_stubs_import_and_names():
    from tworotor_client._pb.tworotor.v1 import common_pb2, session_pb2_grpc

    assert common_pb2.DESCRIPTOR.name == "tworotor/v1/common.proto"
    assert common_pb2.Empty.__module__ == "tworotor_client._pb.tworotor.v1.common_pb2"
    assert hasattr(session_pb2_grpc, "SessionStub")
