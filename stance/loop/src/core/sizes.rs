//! From a runtime model (states, inputs) to the fixed-size library types.

use stance_common::Model;

/// Calls `$body` with `NX`, `NU` bound to the model's sizes as consts: the one place that
/// lists the sizes the fixed-size libraries are instantiated for (the single pendulum, 2
/// states and 1 input; the double pendulum, 4 and 2).
#[macro_export]
macro_rules! with_sizes {
    ($model:expr, |$nx:ident, $nu:ident| $body:expr) => {
        match ($model.nx(), $model.nu()) {
            (2, 1) => {
                const $nx: usize = 2;
                const $nu: usize = 1;
                $body
            }
            (4, 2) => {
                const $nx: usize = 4;
                const $nu: usize = 2;
                $body
            }
            (nx, nu) => unreachable!("no solver instantiated for {nx} states, {nu} inputs"),
        }
    };
}
pub use crate::with_sizes;

/// Rows of a column-major matrix, for JSON.
pub fn rows(m: &nalgebra::DMatrix<f64>) -> Vec<Vec<f64>> {
    (0..m.nrows())
        .map(|i| m.row(i).iter().copied().collect())
        .collect()
}

/// Sizes of a model, for messages.
pub fn describe(model: &Model) -> String {
    format!(
        "{} ({} states, {} inputs)",
        model.name(),
        model.nx(),
        model.nu()
    )
}

/// The model's states with their units, `theta [rad], theta_rate [rad/s]`.
pub fn describe_states(model: &Model) -> String {
    named_with_units(model.states())
}

/// The model's inputs with their units.
pub fn describe_inputs(model: &Model) -> String {
    named_with_units(model.inputs())
}

fn named_with_units(v: &[stance_common::body::Signal]) -> String {
    v.iter()
        .map(|s| format!("{} [{}]", s.name, s.unit))
        .collect::<Vec<_>>()
        .join(", ")
}
