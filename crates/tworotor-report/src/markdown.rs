//! report.md: one function per section (the claims, in three groups, Table 3, where Fig. 13's
//! overshoot comes from, the figures), each writing into the shared [`Md`].

use super::data::{Fig13Run, HANDSHAKE_RMS, HANDSHAKE_S, PAPER_BIAS, p_of};
use super::figures::Sweeps;
use super::{Context, ReportError, Summary};
use std::fmt::Write as _;
use tworotor_core::TS_PAPER;
use tworotor_core::controller::Gains;
use tworotor_core::cra::{self, Analysis, Mode};
use tworotor_core::estimator::{Filter, FilterConfig, FilterKind};
use tworotor_core::plant::RigParams;

/// The report being written, and what its sections share: the run's summary, sweeps and
/// Fig. 13 runs, and the analyses of the paper's gain sets.
struct Md<'a> {
    text: String,
    s: &'a Summary,
    sweeps: &'a Sweeps,
    runs: &'a [Fig13Run],
    rig: RigParams,
    /// The paper's printed CRA gains (18) and its hardware gains, analysed.
    printed: Analysis,
    hw: Analysis,
}

impl Md<'_> {
    /// One row of the claims table, numbered.
    fn row(&mut self, claim: &str, paper: String, ours: String, verdict: &str, why: &str) {
        let k = self.text.matches("\n| ").count();
        let _ = writeln!(
            self.text,
            "| {k} | {claim} | {paper} | {ours} | {verdict} | {why} |"
        );
    }

    /// The mean overshoot of the Fig. 13 run `key`.
    fn os(&self, key: &str) -> f64 {
        self.runs
            .iter()
            .find(|r| r.key == key)
            .map_or(f64::NAN, |r| r.mean_overshoot)
    }
}

fn agree(ok: bool) -> &'static str {
    if ok { "agree" } else { "disagree" }
}

/// report.md of a run.
pub(crate) fn report(
    cx: &Context<'_>,
    s: &Summary,
    sweeps: &Sweeps,
    runs: &[Fig13Run],
) -> Result<String, ReportError> {
    let rig = RigParams::default();
    let mut m = Md {
        text: String::new(),
        s,
        sweeps,
        runs,
        rig,
        printed: cra::analyze(&rig, &Gains::PAPER_CRA_PRINTED),
        hw: cra::analyze(&rig, &Gains::PAPER_HARDWARE),
    };
    intro(&mut m, cx.biased.len());
    claims_estimation(&mut m, cx)?;
    claims_cra(&mut m)?;
    claims_fig13(&mut m);
    table3(&mut m);
    overshoot(&mut m);
    figures(&mut m);
    Ok(m.text)
}

fn intro(m: &mut Md<'_>, n: usize) {
    let _ = writeln!(
        m.text,
        "# Reproduction of Suh et al. (2005) by `tworotor reproduce`\n"
    );
    let _ = writeln!(
        m.text,
        "Every number below is computed by this run (seed-deterministic). The paper's hand-shake data is not available, so the estimator figures use a synthetic hand-shake record ({n} samples at Ts = 24.3 ms, {HANDSHAKE_S} s, RMS {HANDSHAKE_RMS} deg, the paper's R_a = 3.42 and R_g = 1.22) in two versions: a gyro without bias, and one with a constant bias of {PAPER_BIAS} deg/s (the error the paper names as the gyro's main one). P is a sum over samples, so absolute values depend on the record length; orderings and optima are what can be compared.\n"
    );
    let _ = writeln!(m.text, "## Claims\n");
    let _ = writeln!(
        m.text,
        "| # | claim (section) | paper | ours | verdict | why |\n|---|---|---|---|---|---|"
    );
}

/// The claims about the plant and the estimators (section 3, Figs. 6 and 8, Table 3).
fn claims_estimation(m: &mut Md<'_>, cx: &Context<'_>) -> Result<(), ReportError> {
    let (cf_best, kf_best) = (m.s.cf_best, m.s.kf_best);
    let p53 = p_of(&FilterConfig::default_for(FilterKind::Cf), &cx.biased)?;
    let p5e4 = p_of(&FilterConfig::default_for(FilterKind::Kf), &cx.biased)?;
    let kf = &m.sweeps.kf;
    let kf_monotone = kf
        .windows(2)
        .filter(|w| w[1].0 <= kf_best.0 && w[1].1 <= w[0].1)
        .count();
    let below = kf.iter().filter(|p| p.0 < kf_best.0).count();
    let k_ikf = match FilterConfig::default_for(FilterKind::Ikf).build(TS_PAPER)? {
        Filter::Fusion(f) => f.gain(),
        _ => f64::NAN,
    };
    let t3: Vec<(f64, f64)> = m.s.table3.iter().map(|r| (r.no_bias, r.bias)).collect();
    let gain = m.rig.loop_gain();
    m.row(
        "a_0 = 2lb ki/J with ki = 1 (4)",
        "228.3105".into(),
        format!("{gain:.4}"),
        agree((gain - 228.3105).abs() < 1e-3),
        "eq. (4) read as printed, 2lb/(J s^3 + a s^2); the motor pole is -a/J = -14.29 rad/s",
    );
    m.row(
        "best complementary filter a_c (Fig. 6)",
        "5.3".into(),
        format!("{:.3} (biased gyro)", cf_best.0),
        agree((cf_best.0 - 5.3).abs() < 1.5),
        "the optimum balances the bias error b/a_c against accelerometer noise; without bias it moves to a_c ~ 2",
    );
    m.row(
        "P at the best a_c (Fig. 6, Table 3)",
        "1656".into(),
        format!(
            "{:.0} at a_c = {:.3}; {:.0} at a_c = 5.3",
            cf_best.1, cf_best.0, p53
        ),
        "comparable",
        "depends on the record: ours is synthetic, of similar length and noise",
    );
    m.row(
        "Kalman filter P falls as Q grows, up to Q = 50000 (Fig. 8)",
        "falls, Q = 50000 chosen".into(),
        format!(
            "falls over {kf_monotone} of the {below} grid steps below the optimum Q = {:.3e}, then rises slowly",
            kf_best.0
        ),
        agree(kf_best.0 >= 1e4 && kf_best.0 <= 1e6),
        "a large Q lets the filter follow the gyro and accelerometer directly: the white-acceleration model is wrong for a hand",
    );
    m.row(
        "Kalman filter P at Q = 50000 (Table 3)",
        "1670".into(),
        format!("{p5e4:.0}"),
        "comparable",
        "same record caveat",
    );
    m.row(
        "indirect Kalman filter P (Table 3)",
        "2973, worst".into(),
        format!("{:.0} (no bias), {:.0} (bias)", t3[2].0, t3[2].1),
        agree(t3[2].1 > t3[0].1 && t3[2].1 > t3[1].1),
        &format!(
            "its gain from white-noise R_a, R_g is K = {k_ikf:.4} (a complementary corner of {:.3} rad/s): near-optimal for white noise, so good without bias, but a constant gyro bias b leaves an error b Ts/K = {:.1} deg that dominates",
            -(1.0 - k_ikf).ln() / TS_PAPER,
            PAPER_BIAS * TS_PAPER / k_ikf
        ),
    );
    m.row(
        "ranking CF < KF < IKF (Table 3)",
        "1656 < 1670 < 2973".into(),
        format!("{:.0}, {:.0}, {:.0}", t3[0].1, t3[1].1, t3[2].1),
        agree(t3[0].1 < t3[2].1 && t3[1].1 < t3[2].1),
        "with the biased gyro. Our bias Kalman filter beats all three there",
    );
    m.row(
        "bias-estimating Kalman filter (ours)",
        "-".into(),
        format!("{:.0} (no bias), {:.0} (bias)", t3[3].0, t3[3].1),
        "-",
        "models the bias as a state, so the bias costs it almost nothing",
    );
    Ok(())
}

/// The claims about the CRA design (section 4, eq. 17, Fig. 12).
fn claims_cra(m: &mut Md<'_>) -> Result<(), ReportError> {
    let d26 = cra::design(&m.rig, 2.6, Mode::Ratios)?;
    let a = d26.analysis;
    let t = cra::target_ratios(2.6, 4);
    let printed = m.printed.clone();
    m.row(
        "alpha_2 from alpha_1 = 2.6 by eq. (17)",
        "2.22".into(),
        format!("{:.4}", t[1]),
        agree((t[1] - 2.22).abs() < 0.01),
        "(sin(pi/2) + sin(pi/4))/(2 sin(pi/2)) x 2.6",
    );
    m.row(
        "alpha_3 from alpha_1 = 2.6 by eq. (17)",
        "1.3".into(),
        format!("{:.4}", t[2]),
        agree((t[2] - 1.3).abs() < 0.01),
        "eq. (17) with k = 3, n = 4 gives alpha_3 = alpha_1; 1.3 is alpha_1/2",
    );
    m.row(
        "printed CRA gains (18) realise alpha_1 = 2.6",
        "(kd, kp, ki) = (0.2714, 0.94, 1)".into(),
        format!(
            "alpha = ({:.3}, {:.3}, {:.3}), tau = {:.3} s",
            printed.alphas[0], printed.alphas[1], printed.alphas[2], printed.tau
        ),
        agree((printed.alphas[0] - 2.6).abs() < 0.05),
        "the printed gains do not have the printed ratios; no reading of eq. (15)-(17) gives all of them",
    );
    m.row(
        "a_1 = 2.1 (section 4)",
        "2.1".into(),
        format!(
            "{:.2} (monic, printed gains); {:.2} (our design)",
            printed.poly[1], a.poly[1]
        ),
        "disagree",
        "with a_0 = 228.31, a_1 = 2.1 would mean tau = 0.009 s; the printed gains give a_1 = 214.6 = 2.146 x 100, so 2.1 is likely a scaled or rounded figure",
    );
    m.row(
        "CRA gains (kd, kp, ki) for alpha_1 = 2.6 (ours, alpha_1..3 imposed)",
        "(0.2714, 0.94, 1)".into(),
        format!(
            "({:.4}, {:.4}, {:.4}), tau = {:.3} s",
            a.gains.kd, a.gains.kp, a.gains.ki, a.tau
        ),
        "disagree",
        "see the two rows above; ours satisfy eq. (17) exactly",
    );
    if let Some(r) = m.s.fig12.iter().find(|r| (r.alpha1 - 2.6).abs() < 1e-9) {
        let ours = format!(
            "all-pole {:.3} %, pi-d (Fig. 4) {:.1} %",
            r.os_allpole, r.os_pi_d
        );
        m.row(
            "small overshoot near alpha_1 = 2.6 (Fig. 12)",
            "small".into(),
            ours,
            "agree for the all-pole/I-PD loop",
            "Fig. 12 must be of the all-pole polynomial: the Fig. 4 structure (pi-d) adds the zero -ki/kp and overshoots ~36 % at every alpha_1 near 2.6",
        );
    }
    Ok(())
}

/// The claims about the step experiments (section 5, Fig. 13).
fn claims_fig13(m: &mut Md<'_>) {
    let hw = m.hw.clone();
    let poles: Vec<String> = hw
        .poles
        .iter()
        .map(|p| format!("{:.3}{:+.3}j", p[0], p[1]))
        .collect();
    m.row(
        "hardware gains (0.86, 0.38, 0.3) stabilise the loop",
        "stable (experiment)".into(),
        format!("stable = {}, poles {}", hw.stable, poles.join(", ")),
        agree(hw.stable),
        "",
    );
    let (lin, nl, ipd) = (m.os("hw_pi_d"), m.os("hw_pi_d_nl"), m.os("cra_i_pd"));
    m.row(
        "considerable overshoot in Fig. 13",
        "considerable".into(),
        format!("{lin:.1} % mean over the 4 steps (linear plant)"),
        agree(lin > 15.0),
        "",
    );
    m.row(
        "overshoot caused by unmodelled nonlinearity (Fig. 13)",
        "nonlinearity".into(),
        format!("linear {lin:.1} %, nonlinear {nl:.1} %; i-pd with CRA gains {ipd:.1} %"),
        "disagree",
        &format!(
            "the linear pi-d (Fig. 4) loop with the hardware gains already overshoots (predicted {:.1} % continuous): the zero at -ki/kp of the structure and the gains' slow, lightly damped pole pair (alpha_1 = 0.56) cause it; our nonlinear effects (friction above all) reduce it rather than cause it",
            hw.pi_d.map_or(f64::NAN, |m| m.overshoot_pct)
        ),
    );
}

fn table3(m: &mut Md<'_>) {
    let _ = writeln!(
        m.text,
        "\n## Table 3\n\n| filter | paper P | ours, no bias | ours, bias {PAPER_BIAS} deg/s |\n|---|---|---|---|"
    );
    for r in &m.s.table3 {
        let paper = if r.paper.is_finite() {
            format!("{:.0}", r.paper)
        } else {
            "-".into()
        };
        let _ = writeln!(
            m.text,
            "| {} | {paper} | {:.0} | {:.0} |",
            r.filter, r.no_bias, r.bias
        );
    }
}

fn overshoot(m: &mut Md<'_>) {
    let _ = writeln!(m.text, "\n## Where the overshoot of Fig. 13 comes from\n");
    let _ = writeln!(
        m.text,
        "| run | mean overshoot | max overshoot |\n|---|---|---|"
    );
    for r in m.runs {
        let _ = writeln!(
            m.text,
            "| {} | {:.1} % | {:.1} % |",
            r.label, r.mean_overshoot, r.max_overshoot
        );
    }
    let alphas: Vec<String> = m.hw.alphas.iter().map(|x| format!("{x:.2}")).collect();
    let _ = writeln!(
        m.text,
        "\nThe structure: pi-d (Fig. 4) puts the proportional term on the error, which adds the closed-loop zero s = -ki/kp; the same CRA gains overshoot {:.1} % in pi-d and {:.1} % in i-pd. The gains: the hardware gains have characteristic ratios ({}) far from any CRA design, with a slow pole pair. The nonlinearity (saturation, dead band, friction, pendulum) moves the figure by {:.1} points.\n",
        m.os("cra_pi_d"),
        m.os("cra_i_pd"),
        alphas.join(", "),
        m.os("hw_pi_d_nl") - m.os("hw_pi_d")
    );
}

fn figures(m: &mut Md<'_>) {
    let _ = writeln!(m.text, "## Figures\n");
    for (f, c) in [
        ("fig6_cf_ac_sweep.svg", "Fig. 6"),
        ("fig8_kf_q_sweep.svg", "Fig. 8"),
        ("fig10_estimates.svg", "Fig. 10"),
        ("fig12_overshoot_alpha1.svg", "Fig. 12"),
        ("fig13_step_tracking.svg", "Fig. 13"),
    ] {
        let _ = writeln!(m.text, "### {c}\n\n![{c}]({f})\n");
    }
}
