//! The units of the variables `[plant.fmu]` maps, read from the FMU's `modelDescription.xml`
//! (the `fmi` crate's FMI 2.0 schema keeps a variable's `declaredType` but drops its `unit`
//! attribute, so the file is read here with `roxmltree`).
//!
//! stance exchanges SI: torques in N·m, angles in rad, rates in rad/s, the COP in m. A
//! variable's unit is its `<Real unit=...>`, else its `declaredType`'s (`<TypeDefinitions>`).
//! It is accepted when its name is one of the usual spellings of the expected unit, or when
//! `<UnitDefinitions>` defines it with the expected SI base-unit exponents, factor 1 and
//! offset 0 (the exponent of `rad` is free: FMI lets a tool write angles with or without it).
//! A unit of another dimension or of another scale (`deg`, `mm`) is refused, naming it; a
//! variable without a unit is taken to be in the expected one (and said so in `plant.json`).

use std::collections::BTreeMap;

/// An SI unit stance expects on an FMU variable.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Si {
    /// N·m (joint torques).
    NewtonMetre,
    /// rad (joint angles).
    Radian,
    /// rad/s (joint rates).
    RadianPerSecond,
    /// m (the COP).
    Metre,
}

impl Si {
    /// The unit of a model signal, by the unit stance names it with (`stance model`).
    pub fn of_signal(unit: &str) -> Option<Si> {
        match unit {
            "N*m" => Some(Si::NewtonMetre),
            "rad" => Some(Si::Radian),
            "rad/s" => Some(Si::RadianPerSecond),
            "m" => Some(Si::Metre),
            _ => None,
        }
    }

    /// How docs/fmu.md and the messages write it.
    pub fn name(self) -> &'static str {
        match self {
            Si::NewtonMetre => "N.m",
            Si::Radian => "rad",
            Si::RadianPerSecond => "rad/s",
            Si::Metre => "m",
        }
    }

    /// Spellings taken as this unit without a `<UnitDefinitions>` entry.
    fn spellings(self) -> &'static [&'static str] {
        match self {
            Si::NewtonMetre => &["N.m", "N*m", "Nm", "N m", "N·m", "J"],
            Si::Radian => &["rad", "1"],
            Si::RadianPerSecond => &["rad/s", "rad.s-1", "1/s", "s-1"],
            Si::Metre => &["m"],
        }
    }

    /// Exponents of kg, m, s (the other base units are 0; `rad` is free).
    fn exponents(self) -> [i32; 3] {
        match self {
            Si::NewtonMetre => [1, 2, -2],
            Si::Radian => [0, 0, 0],
            Si::RadianPerSecond => [0, 0, -1],
            Si::Metre => [0, 1, 0],
        }
    }
}

/// A `<Unit>` of `<UnitDefinitions>`: its base-unit exponents (kg, m, s, A, K, mol, cd, rad),
/// factor and offset.
#[derive(Clone, Copy, Debug, PartialEq)]
struct Definition {
    exponents: [i32; 8],
    factor: f64,
    offset: f64,
}

/// What a modelDescription.xml says of units: each variable's unit by name, and the
/// definitions of the units.
pub struct Units {
    of_variable: BTreeMap<String, String>,
    definitions: BTreeMap<String, Definition>,
}

impl Units {
    /// Reads `xml` (a modelDescription.xml's text).
    pub fn parse(xml: &str) -> Result<Units, String> {
        let doc = roxmltree::Document::parse(xml).map_err(|e| e.to_string())?;
        let root = doc.root_element();
        let mut types = BTreeMap::new();
        for defs in children(root, "TypeDefinitions") {
            for t in children(defs, "SimpleType") {
                if let (Some(name), Some(real)) = (t.attribute("name"), children(t, "Real").first())
                    && let Some(u) = real.attribute("unit")
                {
                    types.insert(name.to_string(), u.to_string());
                }
            }
        }
        let mut definitions = BTreeMap::new();
        for defs in children(root, "UnitDefinitions") {
            for u in children(defs, "Unit") {
                let Some(name) = u.attribute("name") else {
                    continue;
                };
                let base = children(u, "BaseUnit").first().copied();
                let get = |a: &str| base.and_then(|b| b.attribute(a));
                let int = |a: &str| get(a).and_then(|v| v.parse::<i32>().ok()).unwrap_or(0);
                let num = |a: &str, d: f64| get(a).and_then(|v| v.parse::<f64>().ok()).unwrap_or(d);
                definitions.insert(
                    name.to_string(),
                    Definition {
                        exponents: ["kg", "m", "s", "A", "K", "mol", "cd", "rad"].map(int),
                        factor: num("factor", 1.0),
                        offset: num("offset", 0.0),
                    },
                );
            }
        }
        let mut of_variable = BTreeMap::new();
        for vars in children(root, "ModelVariables") {
            for v in children(vars, "ScalarVariable") {
                let (Some(name), Some(real)) =
                    (v.attribute("name"), children(v, "Real").first().copied())
                else {
                    continue;
                };
                let unit = real.attribute("unit").map(str::to_string).or_else(|| {
                    real.attribute("declaredType")
                        .and_then(|t| types.get(t).cloned())
                });
                if let Some(u) = unit {
                    of_variable.insert(name.to_string(), u);
                }
            }
        }
        Ok(Units {
            of_variable,
            definitions,
        })
    }

    /// The unit `variable` declares, if any.
    pub fn of(&self, variable: &str) -> Option<&str> {
        self.of_variable.get(variable).map(String::as_str)
    }

    /// Whether `variable` is in `want`: `Ok(Some(unit))` when it declares a fitting one,
    /// `Ok(None)` when it declares none, `Err` saying what it declares instead.
    pub fn check(&self, variable: &str, want: Si) -> Result<Option<&str>, String> {
        let Some(unit) = self.of(variable) else {
            return Ok(None);
        };
        if want.spellings().contains(&unit.trim()) {
            return Ok(Some(unit));
        }
        let Some(d) = self.definitions.get(unit) else {
            return Err(format!(
                "unit `{unit}`, which its <UnitDefinitions> does not define: expected {} (SI)",
                want.name()
            ));
        };
        let [kg, m, s] = want.exponents();
        let dims_fit = d.exponents[..3] == [kg, m, s] && d.exponents[3..7] == [0; 4];
        if !dims_fit {
            return Err(format!(
                "unit `{unit}` (base units kg^{} m^{} s^{} rad^{}): not {}, expected {} (SI)",
                d.exponents[0],
                d.exponents[1],
                d.exponents[2],
                d.exponents[7],
                match want {
                    Si::NewtonMetre => "a torque",
                    Si::Radian => "an angle",
                    Si::RadianPerSecond => "an angular rate",
                    Si::Metre => "a length",
                },
                want.name()
            ));
        }
        if d.factor != 1.0 || d.offset != 0.0 {
            return Err(format!(
                "unit `{unit}` is {} {} (factor {}, offset {}): stance exchanges SI; give the FMU a variable in {} (in Modelica, declare it with unit=\"{}\")",
                d.factor,
                want.name(),
                d.factor,
                d.offset,
                want.name(),
                want.name()
            ));
        }
        Ok(Some(unit))
    }
}

/// The child elements of `parent` named `tag`.
fn children<'a, 'i>(parent: roxmltree::Node<'a, 'i>, tag: &str) -> Vec<roxmltree::Node<'a, 'i>> {
    parent.children().filter(|n| n.has_tag_name(tag)).collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    const XML: &str = r#"<?xml version="1.0"?>
<fmiModelDescription fmiVersion="2.0" modelName="m" guid="g">
  <UnitDefinitions>
    <Unit name="N.m"><BaseUnit kg="1" m="2" s="-2"/></Unit>
    <Unit name="deg"><BaseUnit rad="1" factor="0.017453292519943295"/></Unit>
    <Unit name="myrate"><BaseUnit rad="1" s="-1"/></Unit>
    <Unit name="mm"><BaseUnit m="1" factor="0.001"/></Unit>
  </UnitDefinitions>
  <TypeDefinitions>
    <SimpleType name="Modelica.SIunits.Angle"><Real quantity="Angle" unit="rad"/></SimpleType>
    <SimpleType name="Torque"><Real unit="N.m"/></SimpleType>
  </TypeDefinitions>
  <ModelVariables>
    <ScalarVariable name="tau" valueReference="0" causality="input"><Real declaredType="Torque"/></ScalarVariable>
    <ScalarVariable name="phi" valueReference="1" causality="output"><Real declaredType="Modelica.SIunits.Angle"/></ScalarVariable>
    <ScalarVariable name="phi_deg" valueReference="2" causality="output"><Real unit="deg"/></ScalarVariable>
    <ScalarVariable name="w" valueReference="3" causality="output"><Real unit="myrate"/></ScalarVariable>
    <ScalarVariable name="cop" valueReference="4" causality="output"><Real unit="mm"/></ScalarVariable>
    <ScalarVariable name="bare" valueReference="5" causality="output"><Real/></ScalarVariable>
    <ScalarVariable name="odd" valueReference="6" causality="output"><Real unit="furlong"/></ScalarVariable>
  </ModelVariables>
</fmiModelDescription>"#;

    #[test]
    fn declared_types_and_definitions_are_followed() {
        let u = Units::parse(XML).unwrap();
        assert_eq!(u.check("tau", Si::NewtonMetre), Ok(Some("N.m")));
        assert_eq!(u.check("phi", Si::Radian), Ok(Some("rad")));
        assert_eq!(u.check("w", Si::RadianPerSecond), Ok(Some("myrate")));
        assert_eq!(u.check("bare", Si::Radian), Ok(None));
    }

    #[test]
    fn another_scale_or_dimension_is_refused_naming_it() {
        let u = Units::parse(XML).unwrap();
        let deg = u.check("phi_deg", Si::Radian).unwrap_err();
        assert!(deg.contains("`deg` is 0.017453292519943295 rad"), "{deg}");
        let mm = u.check("cop", Si::Metre).unwrap_err();
        assert!(mm.contains("`mm` is 0.001 m"), "{mm}");
        let dim = u.check("tau", Si::Radian).unwrap_err();
        assert!(dim.contains("not an angle, expected rad"), "{dim}");
        let odd = u.check("odd", Si::Metre).unwrap_err();
        assert!(
            odd.contains("`furlong`, which its <UnitDefinitions> does not define"),
            "{odd}"
        );
    }
}
