//! `stance reproduce --sweep`: every claim that is not plainly reproduced, re-judged over the
//! choices the thesis leaves open, one at a time around the committed setting (and the pair
//! that interacts: a longer horizon with a terminal cost), with several seeds where noise
//! matters. Writes `SENSITIVITY.md`: per claim, setting → verdict with the measured numbers,
//! and a conclusion ("holds when …", "fails under every setting tried", "depends on the
//! seed").
//!
//! Each claim is judged by the very function that judges it in `EXPERIMENTS.md`, on runs of
//! its scenarios with the setting applied (written to a scenario folder of their own, so a
//! claim that loads a scenario file gets the changed one too).

use super::{
    Lab, NOT, ORDERING, REPRODUCED, ReproduceOptions, Tables, ch4, ch5, ch6, ch7, run_named,
    scenario_names,
};
use stance_loop::core::Failure;
mod settings;

use settings::{SETTINGS, Setting};
use stance_common::Scenario;
use std::fmt::Write as _;
use std::path::Path;

/// Seeds a setting runs with when the claim's scenarios have noise (the committed seed and
/// the next ones).
pub const SEEDS: u64 = 5;

/// A chapter function that judges claims on a lab's runs.
type JudgeFn = fn(&mut Lab<'_>) -> Result<(), Failure>;

/// A judge of claims: the chapter functions, the scenarios they read (name prefixes), the
/// claims of theirs that the sweep re-judges, and the numbers of the table a claim refers to
/// ("see the table below"), as one line.
struct Judge {
    run: &'static [JudgeFn],
    prefixes: &'static [&'static str],
    ids: &'static [&'static str],
    table: fn(&Tables) -> String,
}

/// The rows of a Markdown table as `first cell: last cell`, joined by `; `.
fn first_last(t: &str) -> String {
    t.lines()
        .filter_map(|l| {
            let c: Vec<&str> = l
                .split('|')
                .map(str::trim)
                .filter(|c| !c.is_empty())
                .collect();
            Some(format!("{}: {}", c.first()?, c.last()?))
        })
        .collect::<Vec<_>>()
        .join("; ")
}

/// Chapter 7's steady rows: `| steady | ε | sd ankle | sd hip | share | COP | COM | τ ankle |
/// τ hip |`.
fn ch7_steady(t: &Tables) -> String {
    t.c7.lines()
        .filter_map(|l| {
            let c: Vec<&str> = l
                .split('|')
                .map(str::trim)
                .filter(|c| !c.is_empty())
                .collect();
            (c.len() == 9 && c[0] == "steady").then(|| {
                format!(
                    "ε {}: rms torque ankle {}, hip {} N·m; sd ankle {}°, hip {}°",
                    c[1], c[7], c[8], c[2], c[3]
                )
            })
        })
        .collect::<Vec<_>>()
        .join("; ")
}

fn no_table(_: &Tables) -> String {
    String::new()
}

const CH4_TRANSIENT: &[&str] = &[
    "ch4-sip-11-transient.",
    "ch4-sip-12-transient.",
    "ch4-sip-21-transient.",
    "ch4-sip-22-transient.",
];

const JUDGES: &[Judge] = &[
    Judge {
        run: &[ch4::fig_4_4_torque_maps],
        prefixes: CH4_TRANSIENT,
        ids: &["Fig. 4.4"],
        table: no_table,
    },
    Judge {
        run: &[ch4::table_4_4],
        prefixes: CH4_TRANSIENT,
        ids: &["Table 4.4"],
        table: |t| first_last(&t.t44),
    },
    Judge {
        run: &[ch4::fig_4_5],
        prefixes: CH4_TRANSIENT,
        ids: &["Fig. 4.5"],
        table: no_table,
    },
    Judge {
        run: &[ch4::table_4_5_and_sway],
        prefixes: &[
            "ch4-sip-11-steady",
            "ch4-sip-12-steady",
            "ch4-sip-21-steady",
            "ch4-sip-22-steady",
        ],
        ids: &["Table 4.5"],
        table: |t| first_last(&t.t45),
    },
    Judge {
        run: &[ch5::table_5_3_and_delay],
        prefixes: &["ch5-lqr-", "ch5-sdhoc-"],
        ids: &["Table 5.3"],
        table: |t| first_last(&t.t53),
    },
    Judge {
        run: &[ch5::table_5_5],
        prefixes: &[
            "ch5-pid-restoration",
            "ch5-lqg-restoration",
            "ch5-sehoc-restoration",
        ],
        ids: &["Table 5.5 (Fig. 5.5)"],
        table: no_table,
    },
    Judge {
        run: &[ch5::table_5_7_and_sway],
        prefixes: &[
            "ch5-pid-maintenance",
            "ch5-lqg-maintenance",
            "ch5-sehoc-maintenance",
        ],
        ids: &["Table 5.7", "Figs. 5.6-5.7 sway"],
        table: no_table,
    },
    Judge {
        run: &[ch6::coordination],
        prefixes: &["ch6-coordination"],
        ids: &["§6.3.3 coordination (Figs. 6.7-6.8)"],
        table: no_table,
    },
    Judge {
        run: &[ch7::table, ch7::claims],
        prefixes: &["ch7-cop-steady"],
        ids: &[
            "§7.2.2 coordination (Fig. 7.8)",
            "§7.2.2 torques (Fig. 7.7)",
        ],
        table: ch7_steady,
    },
];

/// What one claim got under one setting: per seed, the verdict and the measured numbers.
struct Outcome {
    setting: &'static str,
    applies: bool,
    seeds: Vec<(&'static str, String, String)>,
    /// The runs (of any seed) whose body left upright: it fell, or a joint's rms angle
    /// exceeded [`UPRIGHT_RAD`]. A verdict on such runs judges a fall, not the claim.
    left_upright: Vec<String>,
}

/// A joint's rms angle above this (20°) is no longer quiet standing or a restoration.
const UPRIGHT_RAD: f64 = 0.349;

/// The runs of `lab` whose body left upright.
fn left_upright(lab: &Lab<'_>) -> Vec<String> {
    lab.names
        .iter()
        .filter(|n| {
            let a = lab.runs.get(n);
            !a["fell_at_s"].is_null()
                || a["joints"].as_array().is_some_and(|js| {
                    js.iter().any(|j| {
                        j["angle_rad"]["rms"]
                            .as_f64()
                            .is_none_or(|r| !r.is_finite() || r > UPRIGHT_RAD)
                    })
                })
        })
        .cloned()
        .collect()
}

fn rank(v: &str) -> u8 {
    match v {
        REPRODUCED => 2,
        ORDERING => 1,
        _ => 0,
    }
}

/// The scenario files of `dir` whose names start with one of `prefixes` (a prefix ending
/// in `.` must match the whole stem).
fn names(dir: &Path, prefixes: &[&str]) -> Result<Vec<String>, Failure> {
    let mut v = scenario_names(dir)?;
    v.retain(|n| {
        prefixes.iter().any(|p| match p.strip_suffix('.') {
            Some(whole) => n == whole,
            None => n.starts_with(p),
        })
    });
    Ok(v)
}

/// Options of the sweep.
pub struct SweepOptions {
    /// Only the claims whose id contains this.
    pub only: Option<String>,
}

/// The judges of the claims `--only` selects, each with the ids of its claims selected.
fn selected(so: &SweepOptions) -> Result<Vec<(&'static Judge, Vec<&'static str>)>, Failure> {
    let judges: Vec<(&Judge, Vec<&'static str>)> = JUDGES
        .iter()
        .map(|j| {
            let ids = j
                .ids
                .iter()
                .copied()
                .filter(|id| so.only.as_ref().is_none_or(|x| id.contains(x.as_str())))
                .collect::<Vec<_>>();
            (j, ids)
        })
        .filter(|(_, ids)| !ids.is_empty())
        .collect();
    if judges.is_empty() {
        return Err(Failure::usage(format!(
            "--only {}: no swept claim's id contains it (the swept claims: {})",
            so.only.as_deref().unwrap_or(""),
            JUDGES
                .iter()
                .flat_map(|j| j.ids.iter().copied())
                .collect::<Vec<_>>()
                .join("; ")
        )));
    }
    Ok(judges)
}

/// Writes the committed scenarios with `setting` applied and the seed moved by `seed` into
/// `scen` (its parent emptied first); `applies` becomes true when the setting changed any of
/// them (a setting that judges the whole set says so itself).
fn write_set(
    scen: &Path,
    committed: &[Scenario],
    setting: &Setting,
    seed: u64,
    applies: &mut bool,
) -> Result<(), Failure> {
    let dir = scen.parent().unwrap_or(scen);
    let _ = std::fs::remove_dir_all(dir);
    std::fs::create_dir_all(scen).map_err(Failure::io(scen))?;
    let mut set: Vec<Scenario> = committed.to_vec();
    for s in &mut set {
        *applies |= (setting.apply)(s);
        s.seed += seed;
    }
    if let Some(on_set) = setting.on_set {
        *applies = on_set(&mut set)?;
    }
    for s in &set {
        s.validate(&format!("{} ({})", s.name, setting.name))?;
        let text = toml::to_string(s).map_err(|e| Failure::runtime(format!("{}: {e}", s.name)))?;
        let path = scen.join(format!("{}.toml", s.name));
        std::fs::write(&path, text).map_err(Failure::io(&path))?;
    }
    Ok(())
}

/// The judge's verdicts on one run of its claims, appended to `got` (one list per id).
fn judge(
    lab: &Lab<'_>,
    j: &Judge,
    ids: &[&'static str],
    got: &mut [Vec<(&'static str, String, String)>],
) -> Result<(), Failure> {
    let table = (j.table)(&lab.tables);
    for (i, id) in ids.iter().enumerate() {
        let c = lab
            .claims
            .iter()
            .find(|c| c.id == *id)
            .ok_or_else(|| Failure::runtime(format!("sweep: the judge gave no claim {id}")))?;
        let ours = if table.is_empty() {
            c.ours.clone()
        } else {
            c.ours.replace("see the table below", &table)
        };
        got[i].push((c.verdict, ours, c.reason.clone()));
    }
    Ok(())
}

/// Runs the sweep and writes `<doc>/SENSITIVITY.md`.
pub fn sweep(o: &ReproduceOptions, so: &SweepOptions) -> Result<(), Failure> {
    let t0 = std::time::Instant::now();
    let judges = selected(so)?;
    let bar = indicatif::ProgressBar::new((judges.len() * SETTINGS.len()) as u64)
        .with_message("reproduce --sweep");
    let mut results: Vec<(&'static str, Vec<Outcome>)> = Vec::new();
    for (j, ids) in &judges {
        let base = names(&o.scenarios, j.prefixes)?;
        let committed: Vec<Scenario> = base
            .iter()
            .map(|n| Scenario::load(o.scenarios.join(format!("{n}.toml"))))
            .collect::<Result<_, _>>()?;
        let noisy = committed.iter().any(|s| {
            s.process_torque_std()
                .iter()
                .chain(&s.measurement_std())
                .chain(&s.external_torque_std())
                .any(|v| *v > 0.0)
        });
        let seeds = if noisy { SEEDS } else { 1 };
        let mut per_id: Vec<Vec<Outcome>> = ids.iter().map(|_| Vec::new()).collect();
        for (k, setting) in SETTINGS.iter().enumerate() {
            bar.inc(1);
            let mut applies = false;
            let mut left: Vec<String> = Vec::new();
            let mut got: Vec<Vec<(&'static str, String, String)>> =
                ids.iter().map(|_| Vec::new()).collect();
            for seed in 0..seeds {
                let dir = o
                    .out
                    .join("sweep")
                    .join(format!("{}-{k}-{seed}", slug(ids[0])));
                let scen = dir.join("scenarios");
                write_set(&scen, &committed, setting, seed, &mut applies)?;
                if !applies && k > 0 {
                    break;
                }
                let sub = ReproduceOptions {
                    quick: true,
                    out: dir.clone(),
                    doc: dir.clone(),
                    scenarios: scen.clone(),
                    data: o.data.clone(),
                };
                let mut lab = run_named(&sub, base.clone(), false)?;
                for n in left_upright(&lab) {
                    if !left.contains(&n) {
                        left.push(n);
                    }
                }
                for run in j.run {
                    run(&mut lab)?;
                }
                judge(&lab, j, ids, &mut got)?;
            }
            for (i, g) in got.into_iter().enumerate() {
                per_id[i].push(Outcome {
                    setting: setting.name,
                    applies: applies || k == 0,
                    seeds: g,
                    left_upright: left.clone(),
                });
            }
        }
        for (id, outcomes) in ids.iter().zip(per_id) {
            results.push((id, outcomes));
        }
    }
    bar.finish_and_clear();
    let path = o.doc.join("SENSITIVITY.md");
    std::fs::create_dir_all(&o.doc).map_err(Failure::io(&o.doc))?;
    std::fs::write(&path, document(&results, so.only.is_some())).map_err(Failure::io(&path))?;
    eprintln!(
        "reproduce --sweep: {} claims × {} settings in {:.0} s: {}",
        results.len(),
        SETTINGS.len(),
        t0.elapsed().as_secs_f64(),
        path.display()
    );
    Ok(())
}

fn slug(id: &str) -> String {
    id.chars()
        .map(|c| if c.is_ascii_alphanumeric() { c } else { '-' })
        .collect()
}

/// The verdict of an outcome over its seeds: the common one, or "k of n seeds" when they
/// differ.
fn verdict_of(o: &Outcome) -> (Option<&'static str>, String) {
    let first = o.seeds[0].0;
    if o.seeds.iter().all(|s| s.0 == first) {
        let n = o.seeds.len();
        let tag = if n > 1 {
            format!(" ({n} of {n} seeds)")
        } else {
            String::new()
        };
        (Some(first), format!("**{first}**{tag}"))
    } else {
        let best = o
            .seeds
            .iter()
            .map(|s| s.0)
            .max_by_key(|v| rank(v))
            .unwrap_or(NOT);
        let k = o.seeds.iter().filter(|s| s.0 == best).count();
        (
            None,
            format!(
                "**{best}** in {k} of {} seeds, else {}",
                o.seeds.len(),
                o.seeds
                    .iter()
                    .map(|s| s.0)
                    .filter(|v| *v != best)
                    .collect::<Vec<_>>()
                    .join(", ")
            ),
        )
    }
}

/// The conclusion of a claim from its outcomes.
fn conclusion(outcomes: &[Outcome]) -> String {
    let committed = verdict_of(&outcomes[0]).0;
    let Some(base) = committed else {
        let steady: Vec<String> = outcomes[1..]
            .iter()
            .filter(|o| o.applies)
            .filter_map(|o| {
                let v = verdict_of(o).0?;
                (rank(v) > 0).then(|| format!("{} ({v})", o.setting))
            })
            .collect();
        let mut s = "**depends on the seed** under the committed setting".to_string();
        if !steady.is_empty() {
            let _ = write!(s, "; the same in every seed under: {}", steady.join("; "));
        }
        return s + &fell_note(outcomes);
    };
    let better: Vec<String> = outcomes[1..]
        .iter()
        .filter(|o| o.applies && o.left_upright.is_empty())
        .filter_map(|o| {
            let (v, _) = verdict_of(o);
            let v = v?;
            (rank(v) > rank(base)).then(|| format!("{} ({v})", o.setting))
        })
        .collect();
    let fragile: Vec<&str> = outcomes[1..]
        .iter()
        .filter(|o| o.applies && verdict_of(o).0.is_none())
        .map(|o| o.setting)
        .collect();
    let mut s = if better.is_empty() {
        format!(
            "**{} under every setting tried** (committed: {base})",
            if base == NOT { "fails" } else { "no better" }
        )
    } else {
        format!("**holds better when**: {}", better.join("; "))
    };
    if !fragile.is_empty() {
        let _ = write!(s, "; seed-dependent under: {}", fragile.join(", "));
    }
    s + &fell_note(outcomes)
}

/// "; a body leaves upright … under: …" for the settings where one did (empty if none).
fn fell_note(outcomes: &[Outcome]) -> String {
    let fell: Vec<&str> = outcomes
        .iter()
        .filter(|o| o.applies && !o.left_upright.is_empty())
        .map(|o| o.setting)
        .collect();
    if fell.is_empty() {
        String::new()
    } else {
        format!(
            "; a body leaves upright (not judged as the claim) under: {}",
            fell.join(", ")
        )
    }
}

fn document(results: &[(&'static str, Vec<Outcome>)], partial: bool) -> String {
    let mut d = String::new();
    let w = &mut d;
    let _ = writeln!(
        w,
        "# Why each thesis claim holds or fails: sensitivity sweeps\n"
    );
    let _ = writeln!(
        w,
        "Written by `stance reproduce --sweep`{} (do not edit; a test checks that a fresh sweep \
         of a claim reproduces its section). Each claim that `EXPERIMENTS.md` does not plainly \
         reproduce is judged again, by the same rule, on runs of its scenarios under each \
         setting below, one at a time around the committed one (and the pair of a longer \
         horizon with a terminal cost). Where the claim's scenarios have noise, each setting \
         runs with {SEEDS} seeds (the committed seed and the next {}), so a verdict that \
         changes with the seed shows. Torque maps (Fig. 4.4) are on the coarse grid.\n",
        if partial { " --only" } else { "" },
        SEEDS - 1
    );
    let _ = writeln!(
        w,
        "| claim | committed verdict | conclusion |\n| --- | --- | --- |"
    );
    for (id, outcomes) in results {
        let _ = writeln!(
            w,
            "| {id} | {} | {} |",
            verdict_of(&outcomes[0]).1,
            conclusion(outcomes)
        );
    }
    let _ = writeln!(w, "\n## Settings\n");
    let _ = writeln!(w, "| setting | what it changes |\n| --- | --- |");
    for s in SETTINGS {
        let _ = writeln!(w, "| {} | {} |", s.name, s.what);
    }
    let _ = writeln!(w);
    for (id, outcomes) in results {
        let _ = writeln!(w, "## {id}\n");
        let _ = writeln!(w, "Conclusion: {}.\n", conclusion(outcomes));
        let _ = writeln!(
            w,
            "| setting | verdict | ours (first seed) | why |\n| --- | --- | --- | --- |"
        );
        for o in outcomes {
            if !o.applies {
                let _ = writeln!(w, "| {} | – (does not apply) | | |", o.setting);
                continue;
            }
            let (_, mut v) = verdict_of(o);
            if !o.left_upright.is_empty() {
                let _ = write!(
                    v,
                    "; **a body left upright** (fell, or rms angle > 20°): {}",
                    o.left_upright.join(", ")
                );
            }
            let _ = writeln!(
                w,
                "| {} | {v} | {} | {} |",
                o.setting, o.seeds[0].1, o.seeds[0].2
            );
        }
        let _ = writeln!(w);
    }
    d
}
