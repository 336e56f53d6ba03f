//! The loop's payloads as JSON messages of an MCAP file: one JSON object per sample, the
//! arrays cut to their valid length (`n_states`, `n_inputs`), a JSON Schema per payload whose
//! title is the payload's versioned type name (`stance.v3.Measurement`, ...). Foxglove and the
//! `mcap` tools read JSON channels with a `jsonschema` schema as they are.
//!
//! Floats are written shortest-round-trip and read back with serde_json's `float_roundtrip`,
//! so a decoded sample equals the published one bit for bit in every valid field; a NaN or an
//! infinity (a rogue publisher's, refused by the loop) is written as the string `"NaN"`,
//! `"inf"` or `"-inf"`.

use serde_json::{Map, Value, json};
use stance_common::wire::messages::{
    Estimate, MAX_INPUTS, MAX_STATES, Measurement, NO_COMMAND, PROTOCOL_VERSION, Torque,
};
use stance_common::wire::stats::{HOP_NAME_LEN, HopWindow, MAX_HOPS, MAX_STATUSES, Stats};

/// A payload recorded and replayed as JSON.
pub trait Codec: Sized {
    /// The versioned type name (the schema's name and title).
    const TYPE_NAME: &'static str;
    /// The sample as a JSON object.
    fn to_json(&self) -> Value;
    /// The sample from [`Codec::to_json`]'s object; `Err` names the field.
    fn from_json(v: &Value) -> Result<Self, String>;
    /// The JSON Schema of the object.
    fn schema() -> Value;
}

fn num(x: f64) -> Value {
    if x.is_finite() {
        json!(x)
    } else if x.is_nan() {
        json!("NaN")
    } else if x > 0.0 {
        json!("inf")
    } else {
        json!("-inf")
    }
}

fn floats(xs: &[f64]) -> Value {
    Value::Array(xs.iter().map(|x| num(*x)).collect())
}

fn get<'a>(v: &'a Value, key: &str) -> Result<&'a Value, String> {
    v.get(key).ok_or_else(|| format!("field `{key}` missing"))
}

fn u64_of(v: &Value, key: &str) -> Result<u64, String> {
    get(v, key)?
        .as_u64()
        .ok_or_else(|| format!("field `{key}`: expected an unsigned integer"))
}

/// `key` as [`u64_of`], or `default` where the object has no `key` (a field of a later
/// protocol version, read from an earlier version's recording).
fn u64_or(v: &Value, key: &str, default: u64) -> Result<u64, String> {
    match v.get(key) {
        None => Ok(default),
        Some(_) => u64_of(v, key),
    }
}

fn u32_of(v: &Value, key: &str) -> Result<u32, String> {
    u32::try_from(u64_of(v, key)?).map_err(|_| format!("field `{key}`: expected a u32"))
}

fn f64_from(v: &Value, key: &str) -> Result<f64, String> {
    match v {
        Value::Number(n) => n
            .as_f64()
            .ok_or_else(|| format!("field `{key}`: not a float")),
        Value::String(s) if s == "NaN" => Ok(f64::NAN),
        Value::String(s) if s == "inf" => Ok(f64::INFINITY),
        Value::String(s) if s == "-inf" => Ok(f64::NEG_INFINITY),
        _ => Err(format!("field `{key}`: expected a number")),
    }
}

fn f64_of(v: &Value, key: &str) -> Result<f64, String> {
    f64_from(get(v, key)?, key)
}

/// `key`'s array into `out` (the rest stays zero); `Err` if longer than `out`.
fn floats_into(v: &Value, key: &str, out: &mut [f64]) -> Result<(), String> {
    let a = get(v, key)?
        .as_array()
        .ok_or_else(|| format!("field `{key}`: expected an array"))?;
    if a.len() > out.len() {
        return Err(format!(
            "field `{key}`: {} entries, at most {}",
            a.len(),
            out.len()
        ));
    }
    for (o, x) in out.iter_mut().zip(a) {
        *o = f64_from(x, key)?;
    }
    Ok(())
}

fn schema(title: &str, description: &str, properties: Value) -> Value {
    json!({
        "$schema": "https://json-schema.org/draft/2020-12/schema",
        "title": title,
        "description": format!("{description} stance protocol v{PROTOCOL_VERSION} (docs/protocol.md); time stamps CLOCK_MONOTONIC ns, SI units, arrays cut to their valid length."),
        "type": "object",
        "properties": properties,
    })
}

fn int() -> Value {
    json!({"type": "integer", "minimum": 0})
}

fn arr() -> Value {
    json!({"type": "array", "items": {"type": ["number", "string"]}})
}

impl Codec for Measurement {
    const TYPE_NAME: &'static str = "stance.v3.Measurement";
    fn to_json(&self) -> Value {
        let (nx, nu) = (
            (self.n_states as usize).min(MAX_STATES),
            (self.n_inputs as usize).min(MAX_INPUTS),
        );
        json!({
            "seq": self.seq,
            "t_sample_ns": self.t_sample_ns,
            "t_publish_ns": self.t_publish_ns,
            "n_states": self.n_states,
            "n_inputs": self.n_inputs,
            "y": floats(&self.y[..nx]),
            "applied_torque_nm": floats(&self.applied_torque_nm[..nu]),
            "answered_seq": self.answered_seq,
        })
    }
    fn from_json(v: &Value) -> Result<Self, String> {
        let mut m = Measurement {
            seq: u64_of(v, "seq")?,
            t_sample_ns: u64_of(v, "t_sample_ns")?,
            t_publish_ns: u64_of(v, "t_publish_ns")?,
            n_states: u32_of(v, "n_states")?,
            n_inputs: u32_of(v, "n_inputs")?,
            y: [0.0; MAX_STATES],
            applied_torque_nm: [0.0; MAX_INPUTS],
            answered_seq: u64_of(v, "answered_seq")?,
        };
        floats_into(v, "y", &mut m.y)?;
        floats_into(v, "applied_torque_nm", &mut m.applied_torque_nm)?;
        Ok(m)
    }
    fn schema() -> Value {
        schema(
            Self::TYPE_NAME,
            "Plant to estimator, once per tick: the measured state y (sensory-delayed, noisy) and the torque applied over the tick.",
            json!({"seq": int(), "t_sample_ns": int(), "t_publish_ns": int(), "n_states": int(), "n_inputs": int(), "y": arr(), "applied_torque_nm": arr(), "answered_seq": int()}),
        )
    }
}

impl Codec for Estimate {
    const TYPE_NAME: &'static str = "stance.v3.Estimate";
    fn to_json(&self) -> Value {
        let nx = (self.n_states as usize).min(MAX_STATES);
        json!({
            "seq": self.seq,
            "t_sample_ns": self.t_sample_ns,
            "t_publish_ns": self.t_publish_ns,
            "n_states": self.n_states,
            "updates": self.updates,
            "x_control": floats(&self.x_control[..nx]),
            "x_now": floats(&self.x_now[..nx]),
            "compute_ns": self.compute_ns,
            "command_seq": self.command_seq,
            "update_mask": self.update_mask,
        })
    }
    fn from_json(v: &Value) -> Result<Self, String> {
        let mut e = Estimate {
            seq: u64_of(v, "seq")?,
            t_sample_ns: u64_of(v, "t_sample_ns")?,
            t_publish_ns: u64_of(v, "t_publish_ns")?,
            n_states: u32_of(v, "n_states")?,
            updates: u32::try_from(u64_or(v, "updates", 0)?)
                .map_err(|_| "field `updates`: expected a u32".to_string())?,
            x_control: [0.0; MAX_STATES],
            x_now: [0.0; MAX_STATES],
            compute_ns: u64_of(v, "compute_ns")?,
            // A v2 recording's estimates do not say.
            command_seq: u64_or(v, "command_seq", NO_COMMAND)?,
            update_mask: u64_or(v, "update_mask", 0)?,
        };
        floats_into(v, "x_control", &mut e.x_control)?;
        floats_into(v, "x_now", &mut e.x_now)?;
        Ok(e)
    }
    fn schema() -> Value {
        schema(
            Self::TYPE_NAME,
            "Estimator to controller, answering measurement seq: the state predicted to where the answering torque takes effect (x_control) and the current estimate (x_now).",
            json!({"seq": int(), "t_sample_ns": int(), "t_publish_ns": int(), "n_states": int(), "updates": int(), "x_control": arr(), "x_now": arr(), "compute_ns": int(), "command_seq": int(), "update_mask": int()}),
        )
    }
}

impl Codec for Torque {
    const TYPE_NAME: &'static str = "stance.v3.Torque";
    fn to_json(&self) -> Value {
        let nu = (self.n_inputs as usize).min(MAX_INPUTS);
        json!({
            "seq": self.seq,
            "t_sample_ns": self.t_sample_ns,
            "t_publish_ns": self.t_publish_ns,
            "n_inputs": self.n_inputs,
            "status": self.status,
            "torque_nm": floats(&self.torque_nm[..nu]),
            "iterations": self.iterations,
            "solve_ns": self.solve_ns,
            "objective": num(self.objective),
        })
    }
    fn from_json(v: &Value) -> Result<Self, String> {
        let mut t = Torque {
            seq: u64_of(v, "seq")?,
            t_sample_ns: u64_of(v, "t_sample_ns")?,
            t_publish_ns: u64_of(v, "t_publish_ns")?,
            n_inputs: u32_of(v, "n_inputs")?,
            status: u32_of(v, "status")?,
            torque_nm: [0.0; MAX_INPUTS],
            iterations: u32_of(v, "iterations")?,
            reserved: 0,
            solve_ns: u64_of(v, "solve_ns")?,
            objective: f64_of(v, "objective")?,
        };
        floats_into(v, "torque_nm", &mut t.torque_nm)?;
        Ok(t)
    }
    fn schema() -> Value {
        schema(
            Self::TYPE_NAME,
            "Controller to plant (and estimator, as efference copy), answering tick seq: joint torques, solver status and iterations.",
            json!({"seq": int(), "t_sample_ns": int(), "t_publish_ns": int(), "n_inputs": int(), "status": int(), "torque_nm": arr(), "iterations": int(), "solve_ns": int(), "objective": {"type": ["number", "string"]}}),
        )
    }
}

impl Codec for Stats {
    const TYPE_NAME: &'static str = "stance.v3.Stats";
    fn to_json(&self) -> Value {
        let mut hops = Map::new();
        for h in self.hops() {
            hops.insert(
                h.name().to_string(),
                json!({"count": h.count, "p50_ns": h.p50_ns, "p99_ns": h.p99_ns, "max_ns": h.max_ns}),
            );
        }
        json!({
            "seq": self.seq,
            "t_publish_ns": self.t_publish_ns,
            "pid": self.pid,
            "role": self.role,
            "incarnation": self.incarnation,
            "samples": self.samples,
            "window_samples": self.window_samples,
            "window_ns": self.window_ns,
            "misses": self.misses,
            "miss_events": self.miss_events,
            "rejected": self.rejected,
            "statuses": self.statuses.to_vec(),
            "iterations_p50": self.iterations_p50,
            "iterations_max": self.iterations_max,
            "hops": hops,
        })
    }
    fn from_json(v: &Value) -> Result<Self, String> {
        let mut hops = [HopWindow::EMPTY; MAX_HOPS];
        let map = get(v, "hops")?
            .as_object()
            .ok_or("field `hops`: expected an object")?;
        for (h, (name, w)) in hops.iter_mut().zip(map) {
            let n = name.len().min(HOP_NAME_LEN);
            h.name[..n].copy_from_slice(&name.as_bytes()[..n]);
            h.count = u64_of(w, "count")?;
            h.p50_ns = u64_of(w, "p50_ns")?;
            h.p99_ns = u64_of(w, "p99_ns")?;
            h.max_ns = u64_of(w, "max_ns")?;
        }
        let mut statuses = [0u64; MAX_STATUSES];
        for (s, x) in statuses.iter_mut().zip(
            get(v, "statuses")?
                .as_array()
                .ok_or("field `statuses`: expected an array")?,
        ) {
            *s = x.as_u64().ok_or("field `statuses`: expected integers")?;
        }
        Ok(Stats {
            seq: u64_of(v, "seq")?,
            t_publish_ns: u64_of(v, "t_publish_ns")?,
            pid: u32_of(v, "pid")?,
            role: u32_of(v, "role")?,
            incarnation: u32_of(v, "incarnation")?,
            n_hops: map.len().min(MAX_HOPS) as u32,
            samples: u64_of(v, "samples")?,
            window_samples: u64_of(v, "window_samples")?,
            window_ns: u64_of(v, "window_ns")?,
            misses: u64_of(v, "misses")?,
            miss_events: u64_of(v, "miss_events")?,
            rejected: u64_of(v, "rejected")?,
            statuses,
            iterations_p50: u32_of(v, "iterations_p50")?,
            iterations_max: u32_of(v, "iterations_max")?,
            hops,
        })
    }
    fn schema() -> Value {
        schema(
            Self::TYPE_NAME,
            "A loop process's live statistics, ~2 Hz: counts since start, and the last window's rate and hop percentiles (ns). misses / miss_events 18446744073709551615 = not seen by this role.",
            json!({"seq": int(), "t_publish_ns": int(), "pid": int(), "role": {"type": "integer", "description": "0 plant, 1 estimator, 2 controller"}, "incarnation": int(), "samples": int(), "window_samples": int(), "window_ns": int(), "misses": int(), "miss_events": int(), "rejected": int(), "statuses": {"type": "array"}, "iterations_p50": int(), "iterations_max": int(), "hops": {"type": "object"}}),
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The MCAP schema names are the payloads' iceoryx2 type names (`#[type_name]` on the
    /// payloads): a protocol version bump that forgets the recorder fails here.
    #[test]
    fn schema_names_are_the_payloads_type_names() {
        use iceoryx2::prelude::ZeroCopySend;
        // SAFETY: `type_name` only returns the derive's string literal.
        let wire = unsafe {
            [
                <Measurement as ZeroCopySend>::type_name(),
                <Estimate as ZeroCopySend>::type_name(),
                <Torque as ZeroCopySend>::type_name(),
                <Stats as ZeroCopySend>::type_name(),
            ]
        };
        let codec = [
            Measurement::TYPE_NAME,
            Estimate::TYPE_NAME,
            Torque::TYPE_NAME,
            Stats::TYPE_NAME,
        ];
        assert_eq!(codec, wire);
        for n in codec {
            assert!(
                n.starts_with(&format!("stance.v{PROTOCOL_VERSION}.")),
                "{n}"
            );
        }
    }

    /// A deterministic stream of awkward doubles: subnormals, values near rounding
    /// boundaries, large and small exponents.
    fn awkward(i: u64) -> f64 {
        let bits = i
            .wrapping_mul(0x9E37_79B9_7F4A_7C15)
            .rotate_left(17)
            .wrapping_add(i);
        let x = f64::from_bits(bits);
        if x.is_finite() {
            x
        } else {
            (i as f64) * 1e-310
        }
    }

    #[test]
    fn every_valid_field_round_trips_bit_for_bit() {
        for i in 0..2000u64 {
            let mut m = Measurement {
                seq: i,
                t_sample_ns: i * 1_000_000,
                t_publish_ns: i * 1_000_000 + 7,
                n_states: 4,
                n_inputs: 2,
                y: [0.0; MAX_STATES],
                applied_torque_nm: [0.0; MAX_INPUTS],
                answered_seq: i.wrapping_sub(1),
            };
            for k in 0..4 {
                m.y[k] = awkward(i * 8 + k as u64);
            }
            m.applied_torque_nm[0] = awkward(i * 8 + 5);
            m.applied_torque_nm[1] = -awkward(i * 8 + 6);
            let text = serde_json::to_string(&m.to_json()).unwrap();
            let back = Measurement::from_json(&serde_json::from_str(&text).unwrap()).unwrap();
            assert_eq!(back, m, "{text}");
            for (a, b) in back.y.iter().zip(&m.y) {
                assert_eq!(a.to_bits(), b.to_bits(), "{text}");
            }
        }
    }

    #[test]
    fn non_finite_values_survive_as_strings() {
        let t = Torque {
            seq: 3,
            t_sample_ns: 1,
            t_publish_ns: 2,
            n_inputs: 2,
            status: 0,
            torque_nm: [f64::INFINITY, f64::NEG_INFINITY, 0.0, 0.0],
            iterations: 0,
            reserved: 0,
            solve_ns: 5,
            objective: f64::NAN,
        };
        let text = serde_json::to_string(&t.to_json()).unwrap();
        let back = Torque::from_json(&serde_json::from_str(&text).unwrap()).unwrap();
        assert!(back.objective.is_nan());
        assert_eq!(back.torque_nm[..2], t.torque_nm[..2]);
    }

    #[test]
    fn a_bad_message_names_its_field() {
        let v = json!({"seq": 1, "t_sample_ns": 0, "t_publish_ns": 0, "n_states": 9, "x_control": [1.0], "x_now": "x", "compute_ns": 0});
        assert_eq!(
            Estimate::from_json(&v).unwrap_err(),
            "field `x_now`: expected an array"
        );
    }

    #[test]
    fn a_v2_estimate_reads_with_v3_fields_not_told_and_a_bad_one_is_named() {
        let mut v = json!({"seq": 5, "t_sample_ns": 0, "t_publish_ns": 1, "n_states": 1, "updates": 2, "x_control": [1.0], "x_now": [2.0], "compute_ns": 3});
        let e = Estimate::from_json(&v).unwrap();
        assert_eq!(
            (e.updates, e.command_seq, e.update_mask),
            (2, NO_COMMAND, 0)
        );
        v["command_seq"] = json!(4);
        v["update_mask"] = json!(0b101);
        let e = Estimate::from_json(&v).unwrap();
        assert_eq!((e.command_seq, e.update_mask), (4, 0b101));
        assert_eq!(Estimate::from_json(&e.to_json()).unwrap(), e);
        v["update_mask"] = json!("all");
        assert_eq!(
            Estimate::from_json(&v).unwrap_err(),
            "field `update_mask`: expected an unsigned integer"
        );
        v["update_mask"] = json!(1);
        v["updates"] = json!(1u64 << 40);
        assert_eq!(
            Estimate::from_json(&v).unwrap_err(),
            "field `updates`: expected a u32"
        );
    }
}
