//! An FMI 2.0 co-simulation FMU as the plant's body (`stance run --fmu MODEL.fmu`): the
//! plant keeps the clock, the delays, the noise, the torque limit and the records; the FMU
//! integrates the body over each sample with `doStep` (its own integrator inside), taking the
//! joint torques on its inputs and giving the states on its outputs, as `[plant.fmu]` maps them.
//! Loaded with the `fmi` crate; everything the scenario's table names is checked against the
//! FMU's `modelDescription.xml` before the loop starts.

use crate::simulation::{ExternalBody, Plant};
use fmi::fmi2::import::Fmi2Import;
use fmi::fmi2::instance::{CoSimulation, Common, InstanceCS};
use fmi::schema::fmi2::{Causality, ScalarVariable, ScalarVariableElement};
use fmi::traits::FmiImport;
use nalgebra::SVector;
use stance_common::Scenario;
use stance_common::scenario::FmuConfig;
use std::path::Path;
use units::{Si, Units};

pub mod units;

/// A plant whose body is the FMU at `path`, checked against the scenario's `[plant.fmu]`
/// table (`Err` names what does not fit).
pub fn plant_with_fmu<const NX: usize, const NU: usize>(
    scenario: &Scenario,
    path: &Path,
) -> Result<Plant<NX, NU>, String> {
    let cfg = scenario.plant.fmu.as_ref().ok_or_else(|| {
        format!(
            "--fmu {}: the scenario has no [plant.fmu] table mapping the FMU's variables to the model's inputs and states (docs/fmu.md)",
            path.display()
        )
    })?;
    let units: Vec<Si> = scenario
        .model()
        .states()
        .iter()
        .map(|s| Si::of_signal(s.unit).expect("the models' states are in rad and rad/s"))
        .collect();
    let body =
        FmuBody::<NX, NU>::open(path, cfg, &Plant::<NX, NU>::initial_state(scenario), &units)?;
    Ok(Plant::with_body(scenario, Box::new(body)))
}

impl<const NX: usize, const NU: usize> ExternalBody<NX, NU> for FmuBody<NX, NU> {
    fn step(&mut self, tau: &SVector<f64, NU>, dt_s: f64) -> Result<SVector<f64, NX>, String> {
        FmuBody::step(self, tau, dt_s)
    }
    fn cop_m(&mut self, tau: &SVector<f64, NU>) -> Result<Option<f64>, String> {
        FmuBody::cop_m(self, tau)
    }
}

/// The body of an FMU, stepped once per sample.
pub struct FmuBody<const NX: usize, const NU: usize> {
    instance: InstanceCS,
    inputs: [u32; NU],
    outputs: [u32; NX],
    /// The COP output, if `[plant.fmu] cop` names one.
    cop: Option<u32>,
    t_s: f64,
    /// Keeps the unpacked FMU (and its shared library) while the instance lives.
    _import: Fmi2Import,
}

/// What role a variable of `[plant.fmu]` plays, for the messages.
#[derive(Clone, Copy)]
enum Wanted {
    Input,
    Output,
    Parameter,
}

impl Wanted {
    fn fits(self, c: &Causality) -> bool {
        matches!(
            (self, c),
            (Wanted::Input, Causality::Input)
                | (Wanted::Output, Causality::Output)
                | (Wanted::Parameter, Causality::Parameter)
        )
    }
    fn name(self) -> &'static str {
        match self {
            Wanted::Input => "input",
            Wanted::Output => "output",
            Wanted::Parameter => "parameter",
        }
    }
}

fn causality(c: &Causality) -> &'static str {
    match c {
        Causality::Parameter => "parameter",
        Causality::CalculatedParameter => "calculatedParameter",
        Causality::Input => "input",
        Causality::Output => "output",
        Causality::Local => "local",
        Causality::Independent => "independent",
    }
}

impl<const NX: usize, const NU: usize> FmuBody<NX, NU> {
    /// Loads `path`, checks it against `cfg` (the states in `state_units`, the torques in
    /// N·m, the COP in m) and instantiates it at `x0` (set through `cfg.initial`, then read
    /// back from its outputs). Every refusal names the file, the `[plant.fmu]` key and
    /// variable, and what was expected.
    pub fn open(
        path: &Path,
        cfg: &FmuConfig,
        x0: &SVector<f64, NX>,
        state_units: &[Si],
    ) -> Result<Self, String> {
        let file = path.display();
        let import: Fmi2Import = fmi::import::from_path(path)
            .map_err(|e| format!("{file}: not a loadable FMI 2.0 FMU: {e}"))?;
        let md = import.model_description();
        if !md.fmi_version.starts_with("2.") {
            return Err(format!(
                "{file}: FMI version {}: expected 2.0",
                md.fmi_version
            ));
        }
        if md.co_simulation.is_none() {
            return Err(format!(
                "{file}: a model-exchange FMU without <CoSimulation>: stance steps the body with doStep, so it needs a co-simulation FMU (export it for co-simulation)"
            ));
        }
        let Mapping {
            inputs,
            outputs,
            cop,
            initial,
            reals,
            integers,
        } = mapping::<NX, NU>(&file, &md.model_variables.variables, cfg)?;
        check_units(&file, &import, cfg, state_units)?;
        let mut instance = import
            .instantiate_cs("stance-plant", false, false)
            .map_err(|e| {
                format!(
                    "{file}: cannot instantiate its co-simulation binary for this platform: {e}"
                )
            })?;
        let fail = |what: &str, e: fmi::fmi2::Fmi2Error| format!("{file}: {what}: {e:?}");
        instance
            .setup_experiment(None, 0.0, None)
            .map_err(|e| fail("fmi2SetupExperiment", e))?;
        let set = |inst: &mut InstanceCS| -> Result<(), String> {
            for (vr, v) in &reals {
                inst.set_real(&[*vr], &[*v])
                    .map_err(|e| fail("setting a parameter", e))?;
            }
            for (vr, v) in &integers {
                inst.set_integer(&[*vr], &[*v])
                    .map_err(|e| fail("setting a parameter", e))?;
            }
            if !initial.is_empty() {
                inst.set_real(&initial, x0.as_slice())
                    .map_err(|e| fail("setting the initial state", e))?;
            }
            Ok(())
        };
        set(&mut instance)?;
        instance
            .enter_initialization_mode()
            .map_err(|e| fail("fmi2EnterInitializationMode", e))?;
        instance
            .exit_initialization_mode()
            .map_err(|e| fail("fmi2ExitInitializationMode", e))?;
        let mut body = FmuBody {
            instance,
            inputs,
            outputs,
            cop,
            t_s: 0.0,
            _import: import,
        };
        let start = body.state()?;
        if (start - x0).amax() > 1e-12 {
            return Err(format!(
                "{file}: its outputs {:?} after initialisation are {:?}, the scenario's initial state {:?}: name the FMU's parameters that set them in [plant.fmu] initial",
                cfg.outputs,
                start.as_slice(),
                x0.as_slice()
            ));
        }
        Ok(body)
    }

    /// The outputs: the body's state, SI.
    pub fn state(&mut self) -> Result<SVector<f64, NX>, String> {
        let mut x = [0.0; NX];
        self.instance
            .get_real(&self.outputs, &mut x)
            .map_err(|e| format!("the FMU's fmi2GetReal failed: {e:?}"))?;
        Ok(SVector::from(x))
    }

    /// The COP under the torques `tau` now (set on the inputs, the COP output read), when
    /// `[plant.fmu] cop` names one.
    pub fn cop_m(&mut self, tau: &SVector<f64, NU>) -> Result<Option<f64>, String> {
        let Some(vr) = self.cop else {
            return Ok(None);
        };
        self.instance
            .set_real(&self.inputs, tau.as_slice())
            .map_err(|e| format!("the FMU's fmi2SetReal failed at t = {} s: {e:?}", self.t_s))?;
        let mut c = [0.0];
        self.instance.get_real(&[vr], &mut c).map_err(|e| {
            format!(
                "the FMU's fmi2GetReal (cop) failed at t = {} s: {e:?}",
                self.t_s
            )
        })?;
        Ok(Some(c[0]))
    }

    /// One sample: the torques held over `dt_s`, then the state at its end.
    pub fn step(&mut self, tau: &SVector<f64, NU>, dt_s: f64) -> Result<SVector<f64, NX>, String> {
        self.instance
            .set_real(&self.inputs, tau.as_slice())
            .map_err(|e| format!("the FMU's fmi2SetReal failed at t = {} s: {e:?}", self.t_s))?;
        self.instance
            .do_step(self.t_s, dt_s, true)
            .map_err(|e| format!("the FMU's fmi2DoStep failed at t = {} s: {e:?}", self.t_s))?;
        self.t_s += dt_s;
        self.state()
    }
}

/// The value references `[plant.fmu]` names, checked against the model description: the
/// inputs, outputs and initial-state parameters, and the other parameters' values.
struct Mapping<const NX: usize, const NU: usize> {
    inputs: [u32; NU],
    outputs: [u32; NX],
    cop: Option<u32>,
    initial: Vec<u32>,
    reals: Vec<(u32, f64)>,
    integers: Vec<(u32, i32)>,
}

fn mapping<const NX: usize, const NU: usize>(
    file: &std::path::Display<'_>,
    vars: &[ScalarVariable],
    cfg: &FmuConfig,
) -> Result<Mapping<NX, NU>, String> {
    let find = |key: &str, name: &str, want: Wanted| -> Result<&ScalarVariable, String> {
        let v = vars.iter().find(|v| v.name == name).ok_or_else(|| {
            let names: Vec<&str> = vars
                .iter()
                .filter(|v| want.fits(&v.causality))
                .map(|v| v.name.as_str())
                .collect();
            format!(
                "{file}: [plant.fmu] {key}: `{name}`: no such variable in its modelDescription.xml (its {}s: {names:?})",
                want.name()
            )
        })?;
        if !want.fits(&v.causality) {
            return Err(format!(
                "{file}: [plant.fmu] {key}: `{name}` has causality {}: expected {}",
                causality(&v.causality),
                want.name()
            ));
        }
        Ok(v)
    };
    let real = |key: &str, name: &str, want: Wanted| -> Result<u32, String> {
        let v = find(key, name, want)?;
        match v.elem {
            ScalarVariableElement::Real(_) => Ok(v.value_reference),
            _ => Err(format!(
                "{file}: [plant.fmu] {key}: `{name}` is not a Real: expected a Real {}",
                want.name()
            )),
        }
    };
    let count = |key: &str, got: usize, want: usize, what: &str| {
        (got == want).then_some(()).ok_or_else(|| {
            format!("{file}: [plant.fmu] {key}: {got} names: expected {want}, one per {what}")
        })
    };
    count("inputs", cfg.inputs.len(), NU, "joint torque")?;
    count("outputs", cfg.outputs.len(), NX, "state")?;
    let mut inputs = [0u32; NU];
    for (i, n) in cfg.inputs.iter().enumerate() {
        inputs[i] = real("inputs", n, Wanted::Input)?;
    }
    let mut outputs = [0u32; NX];
    for (i, n) in cfg.outputs.iter().enumerate() {
        outputs[i] = real("outputs", n, Wanted::Output)?;
    }
    let cop = cfg
        .cop
        .as_deref()
        .map(|n| real("cop", n, Wanted::Output))
        .transpose()?;
    if !cfg.initial.is_empty() {
        count("initial", cfg.initial.len(), NX, "state")?;
    }
    let initial: Vec<u32> = cfg
        .initial
        .iter()
        .map(|n| real("initial", n, Wanted::Parameter))
        .collect::<Result<_, _>>()?;
    let mut reals = Vec::new();
    let mut integers = Vec::new();
    for (n, value) in &cfg.parameters {
        let v = find("parameters", n, Wanted::Parameter)?;
        match v.elem {
            ScalarVariableElement::Real(_) => reals.push((v.value_reference, *value)),
            ScalarVariableElement::Integer(_) if value.fract() == 0.0 => {
                integers.push((v.value_reference, *value as i32))
            }
            _ => {
                return Err(format!(
                    "{file}: [plant.fmu] parameters: `{n}` = {value}: expected a Real, or a whole number for an Integer"
                ));
            }
        }
    }
    Ok(Mapping {
        inputs,
        outputs,
        cop,
        initial,
        reals,
        integers,
    })
}

/// The units of the mapped variables against SI (`units`): a unit of another dimension or
/// scale is refused; a variable without one is said on stderr to be taken as SI.
fn check_units(
    file: &std::path::Display<'_>,
    import: &Fmi2Import,
    cfg: &FmuConfig,
    state_units: &[Si],
) -> Result<(), String> {
    let md = import.archive_path().join("modelDescription.xml");
    let xml = std::fs::read_to_string(&md)
        .map_err(|e| format!("{file}: cannot read its modelDescription.xml: {e}"))?;
    let units = Units::parse(&xml).map_err(|e| format!("{file}: its modelDescription.xml: {e}"))?;
    let wanted = cfg
        .inputs
        .iter()
        .map(|n| ("inputs", n, Si::NewtonMetre))
        .chain(
            cfg.outputs
                .iter()
                .zip(state_units)
                .map(|(n, u)| ("outputs", n, *u)),
        )
        .chain(cfg.cop.iter().map(|n| ("cop", n, Si::Metre)));
    let mut unitless = Vec::new();
    for (key, name, si) in wanted {
        match units.check(name, si) {
            Ok(Some(_)) => {}
            Ok(None) => unitless.push(format!("{name} ({})", si.name())),
            Err(e) => return Err(format!("{file}: [plant.fmu] {key}: `{name}`: {e}")),
        }
    }
    if !unitless.is_empty() {
        eprintln!(
            "plant: {file}: no unit declared for {}: taken as SI, as stance exchanges them",
            unitless.join(", ")
        );
    }
    Ok(())
}
