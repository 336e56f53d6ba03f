//! The page: `EXPERIMENTS.md` (verdicts, the tables side by side with the thesis's, the
//! figures) and `verdicts.json`.

use super::{Lab, NOT, ORDERING, REPRODUCED, Tables};
use serde_json::{Value, json};
use stance_loop::core::Failure;
use std::fmt::Write as _;

/// Writes `<doc>/EXPERIMENTS.md` and `<out>/verdicts.json`; `took` is the reproduction's
/// wall time, s.
pub(super) fn write(lab: &Lab<'_>, took: f64) -> Result<(), Failure> {
    let Tables {
        maps: map_note,
        t44: t44_rows,
        t45: t45_rows,
        sway: sway_rows,
        t53: t53_rows,
        delay: delay_rows,
        c7,
    } = &lab.tables;
    let mut md = String::new();
    let _ = writeln!(md, "# Reproducing the dissertation's experiments\n");
    let _ = writeln!(
        md,
        "Written by `stance reproduce{}` ({} scenarios in `scenarios/thesis/`, each run with `stance simulate`'s step code — \
the same plant, estimator and controller as the three-process loop, lockstep-equal to it; torque maps on the {} grid). \
Do not edit by hand: rerun the command. The verdicts below are computed from the runs by the rules stated in each row; \
the thesis prints its tables without units or seeds (erratum 12), so numbers are shown side by side and only orderings and \
qualitative claims are judged.\n",
        if lab.o.quick { " --quick" } else { "" },
        lab.names.len(),
        if lab.o.quick {
            "coarse (every 10th point per axis: 21 × 61)"
        } else {
            "full Table 4.2 (201 × 601)"
        }
    );
    let _ = writeln!(
        md,
        "Energy is `Σ |u_k · ω_k|` over the window (N·m·rad/s; the thesis's `E_ab = Σ u x2`, whose printed values are all positive, read as the magnitude of each sample's power; the signed sums are in each run's `analysis.json`). Sway is the rms about upright unless said otherwise.\n"
    );
    let count = |v: &str| lab.claims.iter().filter(|c| c.verdict == v).count();
    let _ = writeln!(
        md,
        "**{} claims: {} reproduced, {} reproduced in ordering only, {} not reproduced.**\n",
        lab.claims.len(),
        count(REPRODUCED),
        count(ORDERING),
        count(NOT)
    );
    let _ = writeln!(
        md,
        "## Verdicts\n\n| table / figure | section | thesis | ours | verdict | why |\n| --- | --- | --- | --- | --- | --- |"
    );
    for c in &lab.claims {
        let _ = writeln!(
            md,
            "| {} | {} | {} | {} | **{}** | {} |",
            c.id, c.section, c.thesis, c.ours, c.verdict, c.reason
        );
    }
    let _ = writeln!(
        md,
        "\n## Table 4.4 — torque energy per window, restoration from 3°\n\n| [m, n] | thesis E[0,5] / E[5,10] / E[10,15] / E[15,20] | ours |\n| --- | --- | --- |\n{t44_rows}"
    );
    let _ = writeln!(
        md,
        "## Table 4.5 — torque energy [0, 20 s], maintenance\n\n| noise | thesis [1,1] / [1,2] / [2,1] / [2,2] | ours |\n| --- | --- | --- |\n{t45_rows}"
    );
    let _ = writeln!(
        md,
        "## §4.7.2 — sway (rms x1, deg), maintenance\n\n| noise | [1,1] / [1,2] / [2,1] / [2,2] |\n| --- | --- |\n{sway_rows}"
    );
    let _ = writeln!(
        md,
        "## Table 5.3 — torque energy from four initial states, one unit of delay\n\n| controller | thesis [0.1] / [0.5] / [2] / [10] | ours |\n| --- | --- | --- |\n{t53_rows}"
    );
    let _ = writeln!(
        md,
        "## §5.2.1 — sway with / without delay (rms x1, deg)\n\n| controller | [0.1, 0.1] | [0.5, 0.5] | [2, 2] | [10, 10] |\n| --- | --- | --- | --- | --- |\n{delay_rows}"
    );
    let _ = writeln!(
        md,
        "## Chapter 7 — COP control\n\n| case | noise | sd ankle [deg] | sd hip [deg] | ankle share | rms COP [cm] | rms COM [cm] | rms ankle torque [N·m] | rms hip torque [N·m] |\n| --- | --- | --- | --- | --- | --- | --- | --- | --- |\n{c7}"
    );
    let _ = writeln!(
        md,
        "## Fig. 4.4 — torque maps\n\n| [m, n] | solves | not converged | Newton iterations median / p99 / max | seconds |\n| --- | --- | --- | --- | --- |\n{map_note}\nThe closed-loop runs above use the live solver at every sample, not the interpolated map the thesis used; the map is drawn to compare its shape. CSVs: `{}/torque-map-<mn>.csv`.\n",
        lab.o.out.display()
    );
    let _ = writeln!(md, "## Figures\n\n| figure | file |\n| --- | --- |");
    for (a, b) in &lab.figures {
        let _ = writeln!(md, "| {a} | {b} |");
    }
    let _ = writeln!(
        md,
        "\nRuns: `{}/runs/<scenario>/` (trajectory.csv, summary.json, analysis.json with SDF fits, report.md). This reproduction took {took:.0} s.",
        lab.o.out.display()
    );
    let doc = lab.o.doc.join("EXPERIMENTS.md");
    std::fs::write(&doc, md).map_err(|e| Failure::runtime(format!("{}: {e}", doc.display())))?;
    let verdicts: Vec<Value> = lab.claims
        .iter()
        .map(|c| json!({"id": c.id, "section": c.section, "verdict": c.verdict, "ours": c.ours, "why": c.reason}))
        .collect();
    let vj = lab.o.out.join("verdicts.json");
    std::fs::write(
        &vj,
        serde_json::to_string_pretty(&verdicts).expect("plain data"),
    )
    .map_err(|e| Failure::runtime(format!("{}: {e}", vj.display())))?;
    println!(
        "reproduce: {} claims — {} reproduced, {} in ordering only, {} not reproduced; {} written in {took:.0} s",
        lab.claims.len(),
        count(REPRODUCED),
        count(ORDERING),
        count(NOT),
        doc.display()
    );
    Ok(())
}
