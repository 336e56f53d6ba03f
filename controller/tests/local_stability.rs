//! The MPC's closed loop linearised about upright (`stance_controller::local`) on the shipped
//! quiet-standing scenarios: issue 48's fall of a COP⁴ cost at a 0.2-s horizon, told before
//! any run, and the terminal cost that holds it.

use stance_common::Scenario;
use stance_controller::local::{Sweep, scenario_sweep};

fn scenario(name: &str) -> String {
    let dir = concat!(env!("CARGO_MANIFEST_DIR"), "/../scenarios/");
    std::fs::read_to_string(format!("{dir}{name}")).unwrap()
}

/// `quiet-standing-mpc.toml` with a stage term `1 (COP / 1 cm)^4` added, the variant of
/// issue 48, with `edit` applied to its text.
fn cop_variant(edit: impl Fn(String) -> String) -> Scenario {
    let text = scenario("quiet-standing-mpc.toml").replace(
        "[terminal]",
        "[[cost]]\nkind = \"cop\"\nweight = 1.0\npower = 4\nscale = 0.01\n\n[terminal]",
    );
    let text = edit(text);
    let s = Scenario::from_toml_str(&text, "variant.toml").unwrap();
    s.validate("variant.toml").unwrap();
    s
}

fn sweep_of(s: &Scenario) -> Sweep {
    scenario_sweep::<4, 2>(s).unwrap().unwrap()
}

#[test]
fn explore() {
    let cases: Vec<(&str, Scenario)> = vec![
        (
            "as shipped",
            Scenario::from_toml_str(&scenario("quiet-standing-mpc.toml"), "x").unwrap(),
        ),
        ("cop4 h20 dare", cop_variant(|t| t)),
        (
            "cop4 h100 dare",
            cop_variant(|t| t.replace("horizon = 20 ", "horizon = 100 ")),
        ),
        (
            "cop4 w1e-4",
            cop_variant(|t| {
                t.replace(
                    "weight = 1.0\npower = 4\nscale = 0.01",
                    "weight = 1e-4\npower = 4\nscale = 0.01",
                )
            }),
        ),
        (
            "cop4 h20 stage_dare",
            cop_variant(|t| {
                let i = t.find("[terminal]").unwrap();
                let j = t.find("[initial]").unwrap();
                format!("{}[terminal]\nkind = \"tail\"\n\n{}", &t[..i], &t[j..])
            }),
        ),
    ];
    let mut cases = cases;
    for h in [20usize, 30, 50, 100] {
        for stage in [false, true] {
            let mut s = if stage {
                cases[4].1.clone()
            } else {
                cases[1].1.clone()
            };
            s.controller.horizon = h;
            cases.push((if stage { "stage" } else { "dare" }, s));
            println!("h {h}");
        }
    }
    for (name, s) in cases {
        let sw = sweep_of(&s);
        println!(
            "{name}: {:?} first {:?} culprits {:?}",
            sw.points
                .iter()
                .map(|p| (p.spectral_radius * 1e4).round() / 1e4)
                .collect::<Vec<_>>(),
            sw.first_unstable,
            sw.culprits
        );
    }
}

#[test]
fn explore_all() {
    for dir in ["../scenarios", "../scenarios/thesis"] {
        let d = concat!(env!("CARGO_MANIFEST_DIR"), "/");
        for e in std::fs::read_dir(format!("{d}{dir}")).unwrap() {
            let p = e.unwrap().path();
            if p.extension().is_none_or(|x| x != "toml") { continue; }
            let s = Scenario::load(&p).unwrap();
            let m = s.model();
            let sw = if m.nx() == 4 { scenario_sweep::<4, 2>(&s).unwrap() } else { scenario_sweep::<2, 1>(&s).unwrap() };
            if let Some(sw) = sw {
                println!("{}: {:?} first {:?} culprits {:?}", p.file_name().unwrap().to_string_lossy(), sw.points.iter().map(|p| (p.spectral_radius * 1e4).round() / 1e4).collect::<Vec<_>>(), sw.first_unstable, sw.culprits);
            }
        }
    }
}
