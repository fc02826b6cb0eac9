// What the page tells the operator when a call fails: a wrong token, a server that is gone, a
// refused command, each in words (the server's own explanation included).
import { Code, ConnectError } from "@connectrpc/connect";

export type Failure = { kind: "token" | "gone" | "refused" | "lease" | "other"; text: string };

export function describe(action: string, e: unknown): Failure {
  const err = ConnectError.from(e);
  const msg = err.rawMessage;
  switch (err.code) {
    case Code.Unauthenticated:
      return {
        kind: "token",
        text: `Wrong token: the server refused it (${msg}). Enter the server's token and press Connect.`,
      };
    case Code.Aborted:
      return { kind: "lease", text: `${action}: control lost (${msg}). Acquire control again.` };
    case Code.PermissionDenied:
    case Code.FailedPrecondition:
    case Code.InvalidArgument:
    case Code.OutOfRange:
    case Code.ResourceExhausted:
      return { kind: "refused", text: `${action} refused: ${msg}` };
    case Code.Unavailable:
    case Code.Canceled:
    case Code.DeadlineExceeded:
      return gone(action, msg);
    case Code.Unknown:
      // fetch() failing (connection refused, reset) surfaces as Unknown with the browser's text.
      if (/fetch|network|load failed|connection/i.test(msg)) return gone(action, msg);
      return { kind: "other", text: `${action} failed: ${msg}` };
    default:
      return { kind: "other", text: `${action} failed (${Code[err.code]}): ${msg}` };
  }
}

/** Why Connect failed; an empty Token field refused by the server is said as the page sees it
 *  (the server's own advice names the gRPC metadata header, which a console user never types). */
export function connectFailure(e: unknown, token: string): Failure {
  const f = describe("Connect", e);
  if (f.kind === "token" && token === "") {
    return { kind: "token", text: "The Token field is empty and this server needs its token: enter it and press Connect." };
  }
  return f;
}

/** How a running sequence's stream ended in error: a server-side CANCELLED is the sequence
 *  being cancelled (by this page or another client), not a lost server. */
export function sequenceEnd(action: string, e: unknown): Failure {
  const err = ConnectError.from(e);
  if (err.code === Code.Canceled && err.rawMessage) {
    return { kind: "refused", text: `${action}: cancelled (${err.rawMessage}).` };
  }
  return describe(action, e);
}

function gone(action: string, msg: string): Failure {
  return {
    kind: "gone",
    text: `Server unreachable (${action}: ${msg}). Reconnecting every second…`,
  };
}
