//! The job identity: the one code that hashes a job's settings into its id, for lierl (which names a
//! job's directory and result by it) and for the worker (which checks a job file it is given against it,
//! through the bindings' `job_identity`). It lives in this crate because this crate is the Rust code
//! both sides load; what is hashed (which fields, which defaults) is lierl's schema and comes in as
//! arguments (src/job.rs `UNHASHED`, `OPTIONAL_FIELDS`; job_schema.json for the worker).
//!
//! The id: SHA-256 of the job's compact JSON with every object's keys sorted, numbers as serde_json
//! writes them (the shortest round-trip digits, laid out by ryu), less the `unhashed` top-level fields
//! and less each optional "table.key" field whose value is its default; the first 8 bytes in hex.

use serde_json::Value;
use sha2::{Digest, Sha256};

/// The id of `job` (a job file's JSON object, taken by value: the fields left out are removed from it):
/// see the module's text. A value that is not an object hashes as it is.
pub fn job_identity(mut value: Value, unhashed: &[&str], optional: &[(&str, &str)]) -> String {
    if let Some(map) = value.as_object_mut() {
        for key in unhashed {
            map.remove(*key);
        }
        // A field added within the schema is hashed only where it differs from the behaviour before it.
        for &(path, default) in optional {
            let Some((table, key)) = path.split_once('.') else { continue };
            if let Some(t) = map.get_mut(table).and_then(Value::as_object_mut) {
                if t.get(key).and_then(Value::as_str) == Some(default) {
                    t.remove(key);
                }
            }
        }
    }
    let mut canonical = String::new();
    write_canonical(&value, &mut canonical);
    Sha256::digest(canonical.as_bytes()).iter().take(8).map(|b| format!("{b:02x}")).collect()
}

/// `value` as compact JSON with the keys of every object sorted (whatever order the map keeps).
fn write_canonical(value: &Value, out: &mut String) {
    match value {
        Value::Object(map) => {
            let mut keys: Vec<&String> = map.keys().collect();
            keys.sort();
            out.push('{');
            for (i, key) in keys.into_iter().enumerate() {
                if i > 0 {
                    out.push(',');
                }
                out.push_str(&serde_json::to_string(key).expect("a string serialises"));
                out.push(':');
                write_canonical(&map[key], out);
            }
            out.push('}');
        }
        Value::Array(items) => {
            out.push('[');
            for (i, item) in items.iter().enumerate() {
                if i > 0 {
                    out.push(',');
                }
                write_canonical(item, out);
            }
            out.push(']');
        }
        scalar => out.push_str(&serde_json::to_string(scalar).expect("a scalar serialises")),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn keys_are_sorted_at_every_depth_and_floats_written_as_serde_json_does() {
        let job: Value = serde_json::from_str(r#"{"b": {"y": 1e-5, "x": 200000.0}, "a": [1.5e-7, 3], "job_id": "x"}"#).unwrap();
        let mut text = String::new();
        write_canonical(&job, &mut text);
        assert_eq!(text, r#"{"a":[1.5e-7,3],"b":{"x":200000.0,"y":0.00001},"job_id":"x"}"#);
        let id = job_identity(job.clone(), &["job_id"], &[]);
        assert_eq!(id.len(), 16);
        assert_eq!(id, job_identity(serde_json::json!({"a": [1.5e-7, 3], "b": {"x": 200000.0, "y": 1e-5}}), &[], &[]));
    }

    #[test]
    fn an_optional_field_at_its_default_is_not_hashed_and_otherwise_is() {
        let optional = [("env.mode", "rel")];
        let plain = serde_json::json!({"env": {"step": 0.1}});
        let at_default = serde_json::json!({"env": {"step": 0.1, "mode": "rel"}});
        let other = serde_json::json!({"env": {"step": 0.1, "mode": "abs"}});
        assert_eq!(job_identity(plain.clone(), &[], &optional), job_identity(at_default.clone(), &[], &optional));
        assert_ne!(job_identity(plain.clone(), &[], &optional), job_identity(other, &[], &optional));
        assert_ne!(job_identity(plain.clone(), &[], &[]), job_identity(at_default.clone(), &[], &[]));
    }
}
