// Who the server takes the console's user for (Session.WhoAmI), and the controls that user's
// role may not use: each control names the RPCs it calls in `data-rpc`, and the server's own
// method -> role table (Identity.methods) decides, so the page keeps no copy of the rules. A
// control the role may not use is disabled with a tooltip saying which role it needs; the server
// refuses such a call anyway (PERMISSION_DENIED), this only spares the user the attempt.
import { Role, type Identity } from "./gen/tworotor/v1/session_pb";

const NAMES: Record<number, string> = {
  [Role.OBSERVER]: "observer",
  [Role.OPERATOR]: "operator",
  [Role.ADMIN]: "admin",
};

export function roleName(r: Role): string {
  return NAMES[r] ?? "unknown";
}

/** The `#who` readout: the user and role, or that the server checks no credentials. */
export function whoText(id: Identity): string {
  if (id.credential === "none") return "no sign-in on this server (everyone is admin)";
  return `${id.name} (${roleName(id.role)})`;
}

export type Gate = { allowed: boolean; why: string };

/** Whether `id` may call every one of `methods` (full names, as on the wire), and if not, why:
 *  the most powerful role among them is named. A method missing from the server's table is
 *  left to the server to judge. */
export function gate(id: Identity, methods: string[]): Gate {
  let need = Role.ROLE_UNSPECIFIED;
  for (const m of methods) {
    const r = id.methods.find((x) => x.method === m)?.role ?? Role.ROLE_UNSPECIFIED;
    if (r > need) need = r;
  }
  if (need <= id.role) return { allowed: true, why: "" };
  return {
    allowed: false,
    // Every role's name starts with a vowel.
    why: `Needs the ${roleName(need)} role: ${id.name || "this user"} is an ${roleName(id.role)}.`,
  };
}

/** The RPCs a control calls, from its `data-rpc` attribute (space-separated). */
function rpcs(e: Element): string[] {
  return (e.getAttribute("data-rpc") ?? "").split(/\s+/).filter((s) => s !== "");
}

/** Enables or disables every `[data-rpc]` control of `root` for `id` (null: the identity is
 *  unknown, everything enabled and the server judges), and writes `who`. */
export function applyIdentity(root: ParentNode, who: HTMLElement, id: Identity | null): void {
  who.textContent = id ? whoText(id) : "unknown";
  for (const e of root.querySelectorAll<HTMLButtonElement | HTMLInputElement>("[data-rpc]")) {
    const g = id ? gate(id, rpcs(e)) : { allowed: true, why: "" };
    e.disabled = !g.allowed;
    if (g.allowed) e.removeAttribute("title");
    else e.title = g.why;
  }
}
