// The recorded run as CSV: the telemetry CSV's columns (gen_columns.ts, the server's one table)
// in its order, one row per loop sample, oldest first.
import { type FilterKind, FilterKindSchema } from "./gen/tworotor/v1/common_pb";
import { TELEMETRY_COLUMNS, type TelemetryColumn } from "./gen_columns";
import { COL, Ring, wallTimeNs } from "./ring";
import { safetyName } from "./safety";

function cell(r: Ring, c: TelemetryColumn, i: number): string {
  const v = r.at(COL[c], i);
  switch (c) {
    case "safety":
      return safetyName(v);
    case "filter":
      return FilterKindSchema.value[v as FilterKind]?.name ?? String(v);
    case "rig_healthy":
      return v ? "true" : "false";
    case "wall_time_unix_ns":
      return wallTimeNs(r, i).toString();
    default:
      return String(v);
  }
}

export function toCsv(r: Ring): string {
  const lines: string[] = [TELEMETRY_COLUMNS.join(",")];
  for (let i = 0; i < r.length; i++) {
    lines.push(TELEMETRY_COLUMNS.map((c) => cell(r, c, i)).join(","));
  }
  return lines.join("\n") + "\n";
}
