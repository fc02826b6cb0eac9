// A fixed-capacity ring of telemetry rows, column by column: the CSV reads it, and it never grows
// (an hour-long page holds as much memory as a minute-long one). The plots have their own
// window (plots.ts).
import { TELEMETRY_COLUMNS, TELEMETRY_FIELDS } from "./gen_columns";
import type { TelemetrySample } from "./gen/tworotor/v1/telemetry_pb";

// The telemetry CSV's columns (gen_columns.ts, generated from the server's one table), then the
// ring's own: wall_time_unix_ns is held in microseconds (exact in a float64 until the year 2255)
// and its last three digits in wall_ns_low, so that the CSV writes the nanoseconds exactly.
export const COLUMNS = [...TELEMETRY_COLUMNS, "wall_ns_low"] as const;

export type Column = (typeof COLUMNS)[number];
export const COL: Record<Column, number> = Object.fromEntries(
  COLUMNS.map((c, i) => [c, i]),
) as Record<Column, number>;

export class Ring {
  readonly capacity: number;
  private readonly cols: Float64Array[];
  private head = 0; // index of the next write
  private len = 0;

  constructor(capacity: number) {
    if (!Number.isInteger(capacity) || capacity < 1) {
      throw new RangeError(`ring capacity ${capacity}: must be a positive integer`);
    }
    this.capacity = capacity;
    this.cols = COLUMNS.map(() => new Float64Array(capacity));
  }

  get length(): number {
    return this.len;
  }

  clear(): void {
    this.head = 0;
    this.len = 0;
  }

  /** Appends one row (one value per COLUMNS entry); the oldest row goes when full. */
  push(row: ArrayLike<number>): void {
    for (let c = 0; c < this.cols.length; c++) this.cols[c][this.head] = row[c];
    this.head = (this.head + 1) % this.capacity;
    if (this.len < this.capacity) this.len++;
  }

  /** The newest value of a column, or NaN when empty. */
  last(col: number): number {
    if (this.len === 0) return NaN;
    return this.cols[col][(this.head - 1 + this.capacity) % this.capacity];
  }

  /** The i-th oldest value of a column. */
  at(col: number, i: number): number {
    const start = (this.head - this.len + this.capacity) % this.capacity;
    return this.cols[col][(start + i) % this.capacity];
  }
}

/** Fills `row` (one value per COLUMNS entry) from a sample: numbers, enums by number, bools as 0/1. */
export function fillRow(s: TelemetrySample, row: Float64Array): void {
  for (const c of TELEMETRY_COLUMNS) row[COL[c]] = Number(s[TELEMETRY_FIELDS[c]]);
  row[COL.wall_time_unix_ns] = Number(s.wallTimeUnixNs / 1000n);
  row[COL.wall_ns_low] = Number(s.wallTimeUnixNs % 1000n);
}

/** wall_time_unix_ns of the i-th oldest row, exactly. */
export function wallTimeNs(r: Ring, i: number): bigint {
  return BigInt(r.at(COL.wall_time_unix_ns, i)) * 1000n + BigInt(r.at(COL.wall_ns_low, i));
}

/** Capacity for `windowS` seconds of rig time at loop period `ts`. */
export function capacityFor(windowS: number, ts: number): number {
  if (!(windowS > 0 && ts > 0 && Number.isFinite(windowS) && Number.isFinite(ts))) {
    throw new RangeError(`window ${windowS} s at period ${ts} s: both must be positive`);
  }
  return Math.ceil(windowS / ts) + 1;
}
