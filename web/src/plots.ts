// The live plots: the window of telemetry they show (preallocated columns, one row per sample,
// the estimation error computed once per sample) and the three uPlot charts over it, built
// once with fixed axis sizes and a static legend, so a redraw is a setData on views of the
// window and nothing else.
import uPlot from "uplot";
import type { TelemetrySample } from "./gen/tworotor/v1/telemetry_pb";
import { SlidingColumns } from "./sliding";

/** The columns of the plots' window. */
export const P = {
  t: 0,
  theta: 1,
  thetaRef: 2,
  thetaHat: 3,
  error: 4,
  uR: 5,
  uL: 6,
  safety: 7,
  wallMs: 8,
} as const;
const COLUMNS = Object.keys(P).length;

export function plotWindow(capacity: number): SlidingColumns {
  return new SlidingColumns(COLUMNS, capacity);
}

/** Fills `row` (length >= the window's columns) with a sample's plotted values. */
export function plotRow(s: TelemetrySample, wallMs: number, row: Float64Array): Float64Array {
  row[P.t] = s.tS;
  row[P.theta] = s.thetaDeg;
  row[P.thetaRef] = s.thetaRefDeg;
  row[P.thetaHat] = s.thetaHatDeg;
  row[P.error] = s.thetaHatDeg - s.thetaDeg;
  row[P.uR] = s.uR;
  row[P.uL] = s.uL;
  row[P.safety] = s.safety;
  row[P.wallMs] = wallMs;
  return row;
}

const HEIGHT = 170;
const BACKGROUND = "#fff"; // the section's background, under the opaque canvas

type Series = { label: string; stroke: string; col: number };

/**
 * A chart whose canvas is opaque: the browser's compositor then copies it instead of blending it
 * over the page on every frame (measured: a third less CPU in Chromium's display compositor
 * with software rendering, BENCHMARKS.md). uPlot makes its own canvas, so its 2d context is
 * asked for with `alpha: false` for the time of the constructor only, and each redraw starts by
 * painting the background (clearing an opaque canvas makes it black).
 */
function chart(el: HTMLElement, title: string, series: Series[]): uPlot {
  const opts: uPlot.Options = {
    title,
    width: Math.max(1, el.clientWidth),
    height: HEIGHT,
    scales: { x: { time: false } },
    axes: [{ label: "t (s)", size: 50 }, { size: 50 }],
    // One-pixel lines: Skia draws them as hairlines; 1.5 px lines are stroked as polygons, which
    // doubled the renderer's CPU per redraw (BENCHMARKS.md).
    series: [{ label: "t" }, ...series.map((s) => ({ label: s.label, stroke: s.stroke, width: 1 }))],
    legend: { live: false },
    cursor: { show: false },
    hooks: {
      drawClear: [
        (u) => {
          u.ctx.fillStyle = BACKGROUND;
          u.ctx.fillRect(0, 0, u.ctx.canvas.width, u.ctx.canvas.height);
        },
      ],
    },
  };
  const proto = HTMLCanvasElement.prototype;
  const getContext = proto.getContext;
  proto.getContext = function (this: HTMLCanvasElement, id: string, o?: object) {
    return getContext.call(this, id, id === "2d" ? { ...o, alpha: false } : o);
  } as typeof getContext;
  try {
    return new uPlot(opts, [[], ...series.map(() => [])], el);
  } finally {
    proto.getContext = getContext;
  }
}

export class Plots {
  private readonly charts: { u: uPlot; el: HTMLElement; cols: number[] }[];

  constructor(els: { angle: HTMLElement; motors: HTMLElement; error: HTMLElement }) {
    const make = (el: HTMLElement, title: string, series: Series[]) => ({
      u: chart(el, title, series),
      el,
      cols: [P.t, ...series.map((s) => s.col)],
    });
    this.charts = [
      make(els.angle, "theta, theta_ref, theta_hat (deg)", [
        { label: "theta", stroke: "#1f77b4", col: P.theta },
        { label: "theta_ref", stroke: "#d62728", col: P.thetaRef },
        { label: "theta_hat", stroke: "#2ca02c", col: P.thetaHat },
      ]),
      make(els.motors, "u_R, u_L (PWM)", [
        { label: "u_R", stroke: "#9467bd", col: P.uR },
        { label: "u_L", stroke: "#ff7f0e", col: P.uL },
      ]),
      make(els.error, "estimation error theta_hat - theta (deg)", [
        { label: "error", stroke: "#8c564b", col: P.error },
      ]),
    ];
  }

  /** Redraws every chart from the window, at once (uPlot's batch: no deferred commit that could
   *  read the window after the next sample moved it). */
  draw(w: SlidingColumns): void {
    for (const c of this.charts) {
      const data = c.cols.map((col) => w.column(col)) as uPlot.AlignedData;
      c.u.batch(() => c.u.setData(data));
    }
  }

  /** Follows the width of each chart's box (the page reflows down to 320 px); true if any
   *  chart changed size, to be redrawn. */
  fit(): boolean {
    let changed = false;
    for (const c of this.charts) {
      const width = Math.max(1, c.el.clientWidth);
      if (width !== c.u.width) {
        c.u.batch(() => c.u.setSize({ width, height: HEIGHT }));
        changed = true;
      }
    }
    return changed;
  }
}
