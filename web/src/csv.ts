// The recorded run as CSV: a header of column names, one row per loop sample, oldest first.
import { COLUMNS, COL, Ring } from "./ring";
import { safetyName } from "./safety";

export function toCsv(r: Ring): string {
  const lines: string[] = [COLUMNS.join(",")];
  for (let i = 0; i < r.length; i++) {
    const cells = COLUMNS.map((_, c) => {
      const v = r.at(c, i);
      return c === COL.safety ? safetyName(v) : String(v);
    });
    lines.push(cells.join(","));
  }
  return lines.join("\n") + "\n";
}
