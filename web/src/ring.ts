// A fixed-capacity ring of telemetry rows, column by column: the CSV reads it, and it never grows
// (an hour-long page holds as much memory as a minute-long one). The plots have their own
// window (plots.ts).

export const COLUMNS = [
  "t_s",
  "seq",
  "wall_ms",
  "theta_ref_deg",
  "theta_deg",
  "theta_hat_deg",
  "u_r",
  "u_l",
  "u",
  "y_a_deg",
  "y_g_dps",
  "safety",
] as const;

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

/** Capacity for `windowS` seconds of rig time at loop period `ts`. */
export function capacityFor(windowS: number, ts: number): number {
  if (!(windowS > 0 && ts > 0 && Number.isFinite(windowS) && Number.isFinite(ts))) {
    throw new RangeError(`window ${windowS} s at period ${ts} s: both must be positive`);
  }
  return Math.ceil(windowS / ts) + 1;
}
