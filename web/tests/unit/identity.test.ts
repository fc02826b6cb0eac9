// Unit tests of identity.ts: which controls a role may use, by the server's table, and what the
// page says about the user.
import { expect, test } from "vitest";
import { create } from "@bufbuild/protobuf";
import { IdentitySchema, MethodRoleSchema, Role } from "../../src/gen/tworotor/v1/session_pb";
import { gate, whoText } from "../../src/identity";

const S = "/tworotor.v1.Session/";
const table = [
  create(MethodRoleSchema, { method: `${S}EmergencyStop`, role: Role.OBSERVER }),
  create(MethodRoleSchema, { method: `${S}Arm`, role: Role.OPERATOR }),
  create(MethodRoleSchema, { method: `${S}ClearEmergencyStop`, role: Role.ADMIN }),
  create(MethodRoleSchema, { method: "/tworotor.v1.Controller/DesignGains", role: Role.OBSERVER }),
  create(MethodRoleSchema, { method: "/tworotor.v1.Controller/SetGains", role: Role.OPERATOR }),
];
const who = (name: string, role: Role, credential = "token") => create(IdentitySchema, { name, role, credential, methods: table });

test("an observer may stop the rig and nothing that flies it", () => {
  const olga = who("olga", Role.OBSERVER);
  expect(gate(olga, [`${S}EmergencyStop`])).toEqual({ allowed: true, why: "" });
  expect(gate(olga, [`${S}Arm`])).toEqual({ allowed: false, why: "Needs the operator role: olga is an observer." });
  expect(gate(olga, [`${S}ClearEmergencyStop`]).why).toBe("Needs the admin role: olga is an observer.");
  // Design alone is a read; design and apply needs what SetGains needs.
  expect(gate(olga, ["/tworotor.v1.Controller/DesignGains"]).allowed).toBe(true);
  expect(gate(olga, ["/tworotor.v1.Controller/DesignGains", "/tworotor.v1.Controller/SetGains"]).why).toBe(
    "Needs the operator role: olga is an observer.",
  );
});

test("an operator flies; only an admin clears the e-stop", () => {
  const oscar = who("oscar", Role.OPERATOR);
  expect(gate(oscar, [`${S}Arm`]).allowed).toBe(true);
  expect(gate(oscar, [`${S}ClearEmergencyStop`]).why).toBe("Needs the admin role: oscar is an operator.");
  expect(gate(who("ada", Role.ADMIN), [`${S}ClearEmergencyStop`]).allowed).toBe(true);
});

test("a method missing from the server's table is left to the server", () => {
  expect(gate(who("olga", Role.OBSERVER), ["/tworotor.v1.Future/Thing"]).allowed).toBe(true);
});

test("the readout names the user and role, or says there is no sign-in", () => {
  expect(whoText(who("olga", Role.OBSERVER))).toBe("olga (observer)");
  expect(whoText(who("", Role.ADMIN, "none"))).toBe("no sign-in on this server (everyone is admin)");
});
