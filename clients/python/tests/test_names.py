"""The filter and structure names: the client reads them as the server and the Rust CLI do,
from the one table of the core (tworotor_client/_names.py, generated from
crates/tworotor-core/src/names.rs and checked for freshness by tests/generated.rs)."""
from __future__ import annotations

import pytest

from tworotor_client import _convert, _names
from tworotor_client._pb.tworotor.v1 import common_pb2
from tworotor_client.errors import InvalidArgument


@pytest.mark.parametrize("name,kind", [
    ("cf", common_pb2.COMPLEMENTARY),
    ("COMPLEMENTARY", common_pb2.COMPLEMENTARY),
    ("kalman", common_pb2.KALMAN),
    ("ikf", common_pb2.INDIRECT_KALMAN),
    ("indirect_kalman", common_pb2.INDIRECT_KALMAN),
    ("Indirect-Kalman", common_pb2.INDIRECT_KALMAN),
    ("indirect", common_pb2.INDIRECT_KALMAN),
    (" bias_kalman ", common_pb2.BIAS_KALMAN),
    ("bkf", common_pb2.BIAS_KALMAN),
])
def test_filter_names_read_as_the_core_reads_them(name, kind):
    assert _convert.filter_kind(name) == kind


@pytest.mark.parametrize("name,structure", [
    ("pi-d", common_pb2.PI_D),
    ("PI_D", common_pb2.PI_D),
    ("i_pd", common_pb2.I_PD),
    ("I-PD", common_pb2.I_PD),
])
def test_structure_names_one_spelling_each(name, structure):
    assert _convert.structure_value(name) == structure


@pytest.mark.parametrize("name", ["pid", "fig4", "ipd", "p-id", "ekf", ""])
def test_names_outside_the_table_are_refused_naming_the_table(name):
    with pytest.raises(InvalidArgument) as e:
        if name in ("ekf", ""):
            _convert.filter_kind(name)
        else:
            _convert.structure_value(name)
    assert "must be one of" in e.value.details


def test_every_table_entry_maps_to_a_proto_value_and_every_kind_has_a_short_name():
    kinds = {_convert.filter_kind(n) for n in _names.FILTER_NAMES}
    assert kinds == {common_pb2.COMPLEMENTARY, common_pb2.KALMAN, common_pb2.INDIRECT_KALMAN, common_pb2.BIAS_KALMAN}
    assert sorted(_convert.FILTER_SHORT.values()) == ["bkf", "cf", "ikf", "kf"]
    assert set(_names.STRUCTURE_NAMES) == {"pi-d", "i-pd"}
    assert _names.normalize("  Bias_Kalman ") == "bias-kalman"


def test_the_server_takes_every_name_of_the_table(fresh_server):
    # What the client sends for each name is what the server runs: every alias of a kind
    # sets that kind on a live server.
    from tworotor_client import Rig

    with Rig(fresh_server.addr) as rig:
        for name, long in _names.FILTER_NAMES.items():
            got = rig.set_filter(name.upper().replace("-", "_"))
            assert got["kind"] == long.upper().replace("-", "_"), name
        rig.set_filter("cf")
