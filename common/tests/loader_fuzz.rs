//! Property test of the scenario loader: no input makes it panic; every refusal names the file.
#![allow(missing_docs)]

use proptest::prelude::*;
use stance_common::Scenario;

const BASE: &str = include_str!("../../scenarios/sip-2-2-transient.toml");

proptest! {
    #![proptest_config(ProptestConfig { cases: 2000, ..ProptestConfig::default() })]

    #[test]
    fn arbitrary_text_never_panics(text in "\\PC{0,400}") {
        if let Err(e) = Scenario::from_toml_str(&text, "fuzz.toml") {
            prop_assert!(e.to_string().starts_with("fuzz.toml: "));
        }
    }

    #[test]
    fn mutated_scenarios_never_panic(pos in 0usize..BASE.len(), cut in 0usize..40, insert in "[ -~]{0,12}") {
        // Splice printable garbage into a valid scenario at a char boundary.
        let mut p = pos.min(BASE.len());
        while !BASE.is_char_boundary(p) { p -= 1; }
        let mut end = (p + cut).min(BASE.len());
        while !BASE.is_char_boundary(end) { end -= 1; }
        let text = format!("{}{}{}", &BASE[..p], insert, &BASE[end..]);
        match Scenario::from_toml_str(&text, "fuzz.toml") {
            Ok(s) => {
                // Whatever loads is usable: the model and cost resolve without panicking.
                let _ = s.model().continuous();
                let _ = s.stage_terms();
                let _ = s.initial_state();
            }
            Err(e) => prop_assert!(e.to_string().starts_with("fuzz.toml: ")),
        }
    }

    #[test]
    fn numeric_values_anywhere_are_checked(v in prop_oneof![Just(f64::NAN), Just(f64::INFINITY), Just(-1.0), Just(0.0), Just(1e300), -1e6f64..1e6]) {
        for key in ["mass_kg = 76.0", "dt_s = 0.02", "inertia_kg_m2 = 66.0", "weight = 0.1", "duration_s = 20.0"] {
            let name = key.split(" = ").next().unwrap();
            let lit = if v.is_nan() { "nan".to_string() } else if v.is_infinite() { "inf".to_string() } else { format!("{v:?}") };
            let text = BASE.replacen(key, &format!("{name} = {lit}"), 1);
            if let Err(e) = Scenario::from_toml_str(&text, "fuzz.toml") {
                prop_assert!(e.to_string().starts_with("fuzz.toml: "));
            }
        }
    }
}
