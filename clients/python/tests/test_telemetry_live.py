"""The telemetry iterator keeps up by design (issue 15, item 2): a consumer that sleeps per
sample sees samples at most max_lag_s behind the loop, one that stalls holds a bounded buffer,
and every sample lost is counted (server `dropped` + client `missed` = the seq gaps)."""
from __future__ import annotations

import time

import grpc
import pytest
from conftest import Server

from tworotor_client import Rig
from tworotor_client._pb.tworotor.v1 import telemetry_pb2, telemetry_pb2_grpc

TS = 0.0243  # the loop period (s); at time scale 1 rig time is wall-clock time


@pytest.fixture
def realtime_server():
    s = Server(time_scale=1.0)  # 41 samples/s, rig seconds = wall seconds
    yield s
    s.stop()


def lost_between(a, b):
    """Samples counted as lost between two consecutive samples a, b of one subscription."""
    return (b["dropped"] - a["dropped"]) + (b["missed"] - a["missed"])


def test_a_slow_consumer_sees_live_samples(realtime_server):
    addr = realtime_server.addr
    with Rig(addr, control=False) as obs, Rig(addr, control=False) as clock:
        lags, gaps, lost, prev = [], 0, 0, None
        stream = obs.telemetry(0, seconds=4.0, max_lag_s=0.25)
        for s in stream:
            lags.append(clock.status()["time_s"] - s["t_s"])  # behind the loop, rig s = wall s
            if prev is not None:
                gaps += s["seq"] - prev["seq"] - 1
                lost += lost_between(prev, s)
            prev = s
            time.sleep(0.05)  # 20 samples/s read of 41 produced
        stream.close()
    # Without the bound the backlog grows by about 0.5 s per second: 2 s behind at the end.
    late = lags[len(lags) // 2 :]
    assert len(lags) > 40
    assert max(late) < 0.25 + 0.2, late
    # Every sample not seen is counted, and about half were not seen.
    assert gaps == lost
    assert lost > 40, (gaps, lost)


def test_a_stalled_consumer_holds_a_bounded_buffer(realtime_server):
    addr = realtime_server.addr
    with Rig(addr, control=False) as obs, Rig(addr, control=False) as clock:
        # Memory bound only: the 20 newest samples are kept.
        stream = obs.telemetry(0, max_lag_s=None, buffer_samples=20)
        a = next(stream)
        time.sleep(2.0)  # stalled: about 82 samples arrive
        assert stream.received >= 60
        assert stream.buffered == 20
        b = next(stream)
        lag = clock.status()["time_s"] - b["t_s"]
        assert lag < 21 * TS + 0.2, lag  # the oldest of the 20 newest
        assert b["seq"] - a["seq"] - 1 == lost_between(a, b)
        assert b["missed"] >= 40
        stream.close()
        # Time bound: after a stall the next sample is at most max_lag_s old.
        stream = obs.telemetry(0, max_lag_s=0.25)
        a = next(stream)
        time.sleep(1.5)
        assert stream.buffered <= 0.25 / TS + 3
        b = next(stream)
        lag = clock.status()["time_s"] - b["t_s"]
        assert lag < 0.25 + 0.2, lag
        assert b["seq"] - a["seq"] - 1 == lost_between(a, b) and b["missed"] >= 20
        stream.close()


def test_a_fast_consumer_loses_nothing(realtime_server):
    with Rig(realtime_server.addr, control=False) as obs:
        samples = list(obs.telemetry(0, seconds=1.0))
    seqs = [s["seq"] for s in samples]
    assert len(samples) >= 25 and seqs == list(range(seqs[0], seqs[0] + len(seqs)))
    assert samples[-1]["missed"] == 0 and samples[-1]["dropped"] == samples[0]["dropped"]


def test_bad_bounds_are_refused(server):
    with Rig(server.addr, control=False) as obs:
        with pytest.raises(ValueError, match="max_lag_s"):
            obs.telemetry(0, max_lag_s=0)
        with pytest.raises(ValueError, match="buffer_samples"):
            obs.telemetry(0, buffer_samples=0)


# A raw grpcio reader (no drainer). With grpcio's defaults its BDP probe grows the HTTP/2
# window until the whole backlog sits in grpcio's buffers, out of the server's sight; with the
# probe off and a small look-ahead window, what it can buffer is bounded, and the server's own
# bound (`SubscribeRequest.max_lag_ms`, 250 ms unset) does the rest.
LOOKAHEAD = 2048
SMALL_WINDOW = [("grpc.http2.bdp_probe", 0), ("grpc.http2.lookahead_bytes", LOOKAHEAD)]


def raw_read(addr, stall_s, sleep_s, read_s, max_lag_ms=None):
    """Subscribes on a fresh raw channel, stalls, then reads for read_s sleeping sleep_s per
    sample; returns (first sample, [(sample, age_s)], samples grpcio can hold)."""
    ch = grpc.insecure_channel(addr, options=SMALL_WINDOW)
    try:
        req = telemetry_pb2.SubscribeRequest(rate_hz=0.0)
        if max_lag_ms is not None:
            req.max_lag_ms = max_lag_ms
        call = telemetry_pb2_grpc.TelemetryStub(ch).Subscribe(req, timeout=stall_s + read_s + 10)
        it = iter(call)
        first = next(it)
        # grpcio may hold a window in its transport and one in the call: twice the look-ahead.
        held = 2 * LOOKAHEAD // (first.ByteSize() + 5) + 2
        time.sleep(stall_s)
        got, t0 = [], time.monotonic()
        for m in it:
            got.append((m, time.time() - m.wall_time_unix_ns / 1e9))
            time.sleep(sleep_s)
            if time.monotonic() - t0 > read_s:
                break
        call.cancel()
        return first, got, held
    finally:
        ch.close()


def test_a_raw_grpcio_reader_resumes_at_live_data_after_a_stall(realtime_server):
    first, got, held = raw_read(realtime_server.addr, stall_s=3.0, sleep_s=0.0, read_s=2.0)
    stale = sum(1 for _, age in got if age > 0.5)
    # Before the server bounded the lag, its queue of 256 samples came on top of grpcio's.
    assert stale <= held, (stale, held)
    assert max(age for _, age in got[-20:]) < 0.25 + 0.2
    seqs = [first.seq] + [m.seq for m, _ in got]
    gaps = sum(b - a - 1 for a, b in zip(seqs, seqs[1:]))
    assert gaps == got[-1][0].dropped - first.dropped  # every skipped sample is counted
    assert gaps >= 3.0 / TS - held - 10, (gaps, held)


def test_a_raw_grpcio_reader_that_sleeps_per_sample_stays_a_bounded_time_behind(realtime_server):
    first, got, held = raw_read(realtime_server.addr, stall_s=0.0, sleep_s=0.05, read_s=5.0)
    late = [age for _, age in got[len(got) // 2 :]]
    # What grpcio holds is read at 20 samples/s, plus the server's 250 ms bound.
    bound = held * 0.05 + 0.25 + 0.2
    assert max(late) < bound, (max(late), bound)
    assert got[-1][0].dropped - first.dropped > 40  # about half of 41/s over 5 s is skipped


def follow(addr, max_lag_ms=None):
    """A raw grpcio Follow on a channel with grpcio's default options: returns (call, grant),
    grant() adding one credit (the reader calls it once per sample it has processed)."""
    import queue

    ch = grpc.insecure_channel(addr)
    grants: "queue.Queue[int]" = queue.Queue()
    sub = telemetry_pb2.SubscribeRequest(rate_hz=0.0)
    if max_lag_ms is not None:
        sub.max_lag_ms = max_lag_ms

    def requests():
        yield telemetry_pb2.FollowRequest(subscribe=sub, credits=1)
        while True:
            n = grants.get()
            if n == 0:
                return
            yield telemetry_pb2.FollowRequest(credits=n)

    call = telemetry_pb2_grpc.TelemetryStub(ch).Follow(requests(), timeout=30)

    def close():
        grants.put(0)
        call.cancel()
        ch.close()

    return call, (lambda: grants.put(1)), close


def test_follow_keeps_a_slow_default_grpcio_reader_live(realtime_server):
    # Without credits, the same reader on Subscribe is seconds behind after 5 s and still
    # losing ground (BENCHMARKS.md, "Python client telemetry: a slow reader").
    call, grant, close = follow(realtime_server.addr)
    try:
        got, t0 = [], time.monotonic()
        for m in call:
            got.append((m, time.time() - m.wall_time_unix_ns / 1e9))
            time.sleep(0.05)  # 20 samples/s read of 41 produced
            grant()
            if time.monotonic() - t0 > 5.0:
                break
    finally:
        close()
    late = [age for _, age in got[len(got) // 2 :]]
    # Each sample is at most max_lag (250 ms) old when the credit for it arrives.
    assert max(late) < 0.25 + 0.1, max(late)
    seqs = [m.seq for m, _ in got]
    gaps = sum(b - a - 1 for a, b in zip(seqs, seqs[1:]))
    assert gaps == got[-1][0].dropped - got[0][0].dropped and gaps > 40


def test_follow_after_a_stall_sends_a_live_sample(realtime_server):
    call, grant, close = follow(realtime_server.addr, max_lag_ms=100)
    try:
        it = iter(call)
        first = next(it)
        time.sleep(3.0)  # stalled, no credit granted: the server sent nothing meanwhile
        grant()
        m = next(it)
        age = time.time() - m.wall_time_unix_ns / 1e9
        assert age < 0.1 + 0.1, age
        assert m.seq - first.seq - 1 == m.dropped - first.dropped >= 3.0 / TS - 10
    finally:
        close()


def test_follow_refuses_a_first_message_without_subscribe(realtime_server):
    ch = grpc.insecure_channel(realtime_server.addr)
    try:
        call = telemetry_pb2_grpc.TelemetryStub(ch).Follow(iter([telemetry_pb2.FollowRequest(credits=1)]), timeout=5)
        with pytest.raises(grpc.RpcError) as e:
            next(iter(call))
        assert e.value.code() == grpc.StatusCode.INVALID_ARGUMENT
        assert "subscribe" in e.value.details()
    finally:
        ch.close()
