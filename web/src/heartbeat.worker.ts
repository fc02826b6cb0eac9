// The heartbeat, in a dedicated worker: its timers are not throttled in a background tab and do
// not wait behind the page's rendering, so the lease does not lapse while the page is busy.
// The page starts it with the lease and stops it; closing the tab ends it, and the lease runs out.
import { createGrpcWebTransport } from "@connectrpc/connect-web";
import type { Interceptor } from "@connectrpc/connect";
import { beat } from "./lease";
import { describe } from "./messages";

export type Start = { baseUrl: string; token: string; leaseId: string; timeoutMs: number; intervalMs: number };
export type Report = { leaseId: string; beats: number; remainingMs: number } | { leaseId: string; error: string };

let current = "";

self.onmessage = (e: MessageEvent<Start | null>) => {
  current = e.data?.leaseId ?? "";
  if (e.data) void run(e.data);
};

async function run(s: Start): Promise<void> {
  const auth: Interceptor = (next) => (req) => {
    if (s.token) req.header.set("authorization", `Bearer ${s.token}`);
    return next(req);
  };
  const t = createGrpcWebTransport({ baseUrl: s.baseUrl, useBinaryFormat: true, interceptors: [auth] });
  // The server's interval (Lease.heartbeat_interval_ms), not one of the page's own.
  const every = s.intervalMs;
  let beats = 0;
  while (current === s.leaseId) {
    const t0 = performance.now();
    try {
      const remainingMs = await beat(t, s.leaseId, s.timeoutMs);
      beats++;
      if (current === s.leaseId) postMessage({ leaseId: s.leaseId, beats, remainingMs } satisfies Report);
    } catch (err) {
      if (current === s.leaseId) postMessage({ leaseId: s.leaseId, error: describe("Heartbeat", err).text } satisfies Report);
      return;
    }
    await new Promise((r) => setTimeout(r, Math.max(0, every - (performance.now() - t0))));
  }
}
