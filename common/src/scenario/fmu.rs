//! `[plant.fmu]`: an FMU as the plant's body (`stance run --fmu`, docs/fmu.md).

use serde::{Deserialize, Serialize};

/// `[plant.fmu]`: an FMU's variables mapped to the model's inputs and states, by name.
#[derive(Clone, Debug, Deserialize, Serialize, PartialEq, Default)]
#[serde(deny_unknown_fields)]
pub struct FmuConfig {
    /// The FMU's Real inputs that take the joint torques, N·m, one per input in model order.
    pub inputs: Vec<String>,
    /// The FMU's Real outputs that are the states, SI, one per state in model order.
    pub outputs: Vec<String>,
    /// The FMU's Real output that is the centre of pressure, m, forward of the ankle (none:
    /// the plant computes the COP from the states with the scenario's body, as for its own).
    #[serde(default)]
    pub cop: Option<String>,
    /// The FMU's parameters that take the scenario's initial state, one per state (none: the
    /// FMU's own start values must be the scenario's initial state).
    #[serde(default)]
    pub initial: Vec<String>,
    /// Other parameters set before initialisation, by name (a Real, or an Integer given as a
    /// whole number).
    #[serde(default)]
    pub parameters: std::collections::BTreeMap<String, f64>,
}
