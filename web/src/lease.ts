// The page's side of the control lease: one heartbeat as a single gRPC-Web call (how often is
// the server's Lease.heartbeat_interval_ms). Browsers cannot stream a request body, so each beat is its own Heartbeat call
// carrying one message (the server renews the lease, answers once, and ends the call when the
// request stream ends); closing the tab stops the beats and the lease runs out on the server.
import type { Transport } from "@connectrpc/connect";
import type { DescMethodStreaming } from "@bufbuild/protobuf";
import { Session, HeartbeatRequestSchema, LeaseStatusSchema } from "./gen/tworotor/v1/session_pb";

const oneShot = {
  ...Session.method.heartbeat,
  methodKind: "server_streaming",
} as unknown as DescMethodStreaming<typeof HeartbeatRequestSchema, typeof LeaseStatusSchema>;

/** One heartbeat; resolves to the remaining lease time (ms), rejects with the server's error. */
export async function beat(t: Transport, leaseId: string, timeoutMs: number): Promise<number> {
  const res = await t.stream(oneShot, undefined, timeoutMs, undefined, one({ leaseId }));
  let remaining = -1;
  for await (const m of res.message) remaining = m.valid ? m.remainingMs : -1;
  if (remaining < 0) throw new Error("the heartbeat got no lease status back");
  return remaining;
}

async function* one<T>(m: T): AsyncIterable<T> {
  yield m;
}
