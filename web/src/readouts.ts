// The page's readouts (status, heartbeat, sequence progress) are written in the next repaint,
// not when their news arrives: the heartbeat alone reports up to 20 times a second, and each
// write on its own would be a frame of its own. Only what differs from what is shown is written.

type Text = { textContent: string | null };
type Value = { value: number };
type Data = { dataset: Record<string, string | undefined> };

export class Readouts {
  // Per element, per property ("text", "value", "data-KEY"): the newest write asked for.
  private readonly pending = new Map<object, Map<string, () => void>>();

  /** `changed` is called when a write is pending (it asks for a repaint). */
  constructor(private readonly changed: () => void) {}

  text(el: Text, text: string): void {
    this.write(el, "text", el.textContent === text, () => {
      if (el.textContent !== text) el.textContent = text;
    });
  }

  value(el: Value, v: number): void {
    this.write(el, "value", el.value === v, () => {
      if (el.value !== v) el.value = v;
    });
  }

  /** A data-* attribute, e.g. the safety state the CSS colours by. */
  data(el: Data, key: string, v: string): void {
    this.write(el, `data-${key}`, el.dataset[key] === v, () => {
      if (el.dataset[key] !== v) el.dataset[key] = v;
    });
  }

  /** Writes what is pending. */
  flush(): void {
    const writes = [...this.pending.values()];
    this.pending.clear();
    for (const props of writes) for (const w of props.values()) w();
  }

  private write(el: object, prop: string, shown: boolean, w: () => void): void {
    const props = this.pending.get(el);
    // Already on the page and nothing else pending for it: nothing to do, no repaint.
    if (shown && !props?.has(prop)) return;
    if (props) props.set(prop, w);
    else this.pending.set(el, new Map([[prop, w]]));
    this.changed();
  }
}
