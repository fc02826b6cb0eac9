// When the page repaints what changed: at most once per interval, at once when a change comes
// after a quiet interval (so the plotted data is fresh), never while the tab is hidden, and once
// as soon as it shows again. Each repaint is a frame the browser composites, which under
// software rendering costs a few milliseconds of CPU whatever was drawn (BENCHMARKS.md), so the
// plots, the readouts and the heartbeat share these frames instead of each making its own.

/** What the scheduler needs of the page; main.ts passes the browser's, the tests a fake one. */
export type Clock = {
  now(): number;
  later(f: () => void, ms: number): void;
  hidden(): boolean;
};

export class Redraw {
  private dirty = false;
  private waiting = false;
  private last = -Infinity;
  /** Repaints so far. */
  count = 0;

  constructor(
    private readonly paint: () => void,
    readonly intervalMs: number,
    private readonly clock: Clock,
  ) {
    if (!(intervalMs > 0 && Number.isFinite(intervalMs))) {
      throw new RangeError(`redraw interval ${intervalMs} ms: must be positive`);
    }
  }

  /** Something on the page changed: it will be painted within one interval (once visible). */
  request(): void {
    this.dirty = true;
    this.schedule();
  }

  /** The tab's visibility changed: a tab that shows again is painted at once. */
  visibilityChanged(): void {
    this.schedule();
  }

  private schedule(): void {
    if (this.waiting || !this.dirty || this.clock.hidden()) return;
    this.waiting = true;
    this.clock.later(() => this.fire(), Math.max(0, this.last + this.intervalMs - this.clock.now()));
  }

  private fire(): void {
    this.waiting = false;
    // Hidden in the meantime: the change stays pending until the tab shows again.
    if (!this.dirty || this.clock.hidden()) return;
    this.dirty = false;
    this.last = this.clock.now();
    this.count++;
    this.paint();
  }
}
