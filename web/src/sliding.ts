// The plots' window: the newest `capacity` rows of a few columns, each column a preallocated
// array of twice that length. A row is appended in place; when the end is reached the window's
// rows are moved back to the start once (every `capacity` appends), so each column of the window
// is always one contiguous run that the plots take as a view, with no copy per redraw.

export class SlidingColumns {
  readonly capacity: number;
  private readonly cols: Float64Array[];
  private start = 0;
  private len = 0;

  constructor(columns: number, capacity: number) {
    if (!Number.isInteger(capacity) || capacity < 1) {
      throw new RangeError(`window capacity ${capacity}: must be a positive integer`);
    }
    if (!Number.isInteger(columns) || columns < 1) {
      throw new RangeError(`window columns ${columns}: must be a positive integer`);
    }
    this.capacity = capacity;
    this.cols = Array.from({ length: columns }, () => new Float64Array(2 * capacity));
  }

  get length(): number {
    return this.len;
  }

  clear(): void {
    this.start = 0;
    this.len = 0;
  }

  /** Appends one row (one value per column); the oldest row leaves the window when it is full. */
  push(row: ArrayLike<number>): void {
    if (this.start + this.len === 2 * this.capacity) {
      for (const c of this.cols) c.copyWithin(0, this.start, this.start + this.len);
      this.start = 0;
    }
    const i = this.start + this.len;
    for (let c = 0; c < this.cols.length; c++) this.cols[c][i] = row[c];
    if (this.len < this.capacity) this.len++;
    else this.start++;
  }

  /** A column of the window, oldest first: a view, valid until the next push or clear. */
  column(c: number): Float64Array {
    return this.cols[c].subarray(this.start, this.start + this.len);
  }

  /** The newest value of a column, or NaN when empty. */
  last(c: number): number {
    return this.len === 0 ? NaN : this.cols[c][this.start + this.len - 1];
  }
}
