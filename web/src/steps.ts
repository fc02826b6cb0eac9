// The custom step list of the sequence entry: "deg:hold_s" pairs separated by commas or spaces,
// each setpoint inside the envelope, each hold positive.

export type Step = { thetaRefDeg: number; holdS: number };

export function parseSteps(text: string, envelopeDeg: number): Step[] {
  const parts = text.split(/[\s,;]+/).filter((p) => p.length > 0);
  if (parts.length === 0) throw new Error("no steps: write them as deg:seconds, e.g. 10:5, 0:5");
  return parts.map((p, i) => {
    const m = /^([-+]?[0-9]*\.?[0-9]+(?:e[-+]?\d+)?):([0-9]*\.?[0-9]+(?:e[-+]?\d+)?)$/i.exec(p);
    if (!m) throw new Error(`step ${i + 1} '${p}': write it as deg:seconds, e.g. 10:5`);
    const deg = Number(m[1]);
    const hold = Number(m[2]);
    checkSetpoint(deg, envelopeDeg, `step ${i + 1}`);
    if (!(hold > 0 && hold <= 3600)) throw new Error(`step ${i + 1}: hold ${hold} s must be in (0, 3600]`);
    return { thetaRefDeg: deg, holdS: hold };
  });
}

export function checkSetpoint(deg: number, envelopeDeg: number, what = "setpoint"): number {
  if (!Number.isFinite(deg)) throw new Error(`${what}: not a number`);
  if (Math.abs(deg) > envelopeDeg) {
    throw new Error(`${what} ${deg} deg: outside the envelope of ±${envelopeDeg} deg`);
  }
  return deg;
}

/** Fixed-point text of a step-summary figure; NaN and the "not settled" -1 in words. */
export function fmt(v: number, digits = 2, unsettled = false): string {
  if (Number.isNaN(v)) return "n/a";
  if (unsettled && v < 0) return "not settled";
  return v.toFixed(digits);
}
