//! Generic `--set KEY=VALUE` overrides on the raw TOML tree.
//!
//! KEY is a dotted path into the file. A numeric segment addresses an array
//! entry by the paper's 1-based number (`shaft.elements.7.length_mm`) or a
//! table whose keys are numbers (`bearings.1.clearance_um`). The override
//! replaces an existing value or adds a key to an existing table; whether an
//! added key is known is decided by the strict schema afterwards, so an
//! unknown key is always reported by name.

use super::MachineError;
use toml::Value;

/// One parsed `KEY=VALUE` override.
#[derive(Debug, Clone, PartialEq)]
pub struct Override {
    pub key: String,
    pub value: Value,
}

impl Override {
    /// Parses `KEY=VALUE`. VALUE is read as a TOML value (number, boolean,
    /// quoted string, array); anything that is not valid TOML is taken as a
    /// bare string, so `--set bearings.support=linear` works without quotes.
    pub fn parse(s: &str) -> Result<Override, MachineError> {
        let (key, raw) = s.split_once('=').ok_or_else(|| MachineError::Override {
            key: s.to_string(),
            message: "expected KEY=VALUE".into(),
            fix: "write it as e.g. `--set bearings.1.clearance_um=40`".into(),
        })?;
        let key = key.trim().to_string();
        if key.is_empty() || key.split('.').any(str::is_empty) {
            return Err(MachineError::Override {
                key,
                message: "empty key segment".into(),
                fix: "use a dotted path such as `shaft.elements.7.length_mm`".into(),
            });
        }
        let raw = raw.trim();
        let value = match toml::from_str::<toml::Table>(&format!("v = {raw}")) {
            Ok(mut t) => t.remove("v").unwrap_or(Value::String(raw.to_string())),
            Err(_) => Value::String(raw.to_string()),
        };
        Ok(Override { key, value })
    }
}

/// Applies overrides in order to a parsed machine file tree.
pub fn apply(root: &mut Value, overrides: &[Override]) -> Result<(), MachineError> {
    for o in overrides {
        apply_one(root, o)?;
    }
    Ok(())
}

fn apply_one(root: &mut Value, o: &Override) -> Result<(), MachineError> {
    let segs: Vec<&str> = o.key.split('.').collect();
    let mut cur = root;
    let mut walked = String::new();
    for (i, seg) in segs.iter().enumerate() {
        let last = i + 1 == segs.len();
        if !walked.is_empty() {
            walked.push('.');
        }
        walked.push_str(seg);
        let err = |message: String, fix: String| MachineError::Override {
            key: o.key.clone(),
            message,
            fix,
        };
        cur = match cur {
            Value::Table(t) => {
                if last {
                    if let Some(old) = t.get(*seg) {
                        check_same_kind(old, &o.value).map_err(|m| {
                            err(
                                m.to_string(),
                                format!("give `{}` a value of the same type", o.key),
                            )
                        })?;
                    }
                    t.insert((*seg).to_string(), o.value.clone());
                    return Ok(());
                }
                if !t.contains_key(*seg) {
                    return Err(err(
                        format!("`{walked}` does not exist in the machine file"),
                        format!(
                            "known keys here: {}",
                            t.keys().cloned().collect::<Vec<_>>().join(", ")
                        ),
                    ));
                }
                t.get_mut(*seg).expect("checked above")
            }
            Value::Array(a) => {
                let n: usize = seg.parse().map_err(|_| {
                    err(
                        format!("`{walked}`: an array entry needs a 1-based number, not `{seg}`"),
                        "address entries by the paper's number, e.g. `shaft.elements.7`".into(),
                    )
                })?;
                let len = a.len();
                if n == 0 || n > len {
                    return Err(err(
                        format!("`{walked}`: entry {n} does not exist (there are {len}, numbered from 1)"),
                        format!("use a number from 1 to {len}"),
                    ));
                }
                if last {
                    check_same_kind(&a[n - 1], &o.value).map_err(|m| {
                        err(
                            m.to_string(),
                            format!("give `{}` a value of the same type", o.key),
                        )
                    })?;
                    a[n - 1] = o.value.clone();
                    return Ok(());
                }
                &mut a[n - 1]
            }
            _ => {
                return Err(err(
                    format!(
                        "`{walked}` is a value, not a table, so it has no key `{}`",
                        segs[i]
                    ),
                    "shorten the key to the value itself".into(),
                ))
            }
        };
    }
    Ok(())
}

/// An override whose value is of another kind than the value it replaces.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("expected a {expected} but got a {got} (`{value}`)")]
pub struct KindMismatch {
    /// TOML type names of the old and the new value.
    pub expected: &'static str,
    pub got: &'static str,
    /// The new value as written in TOML.
    pub value: String,
}

/// A replacement must keep the kind of value (numbers may switch between
/// integer and float); a table cannot be replaced by a scalar.
fn check_same_kind(old: &Value, new: &Value) -> Result<(), KindMismatch> {
    use Value::*;
    let ok = matches!(
        (old, new),
        (Integer(_) | Float(_), Integer(_) | Float(_))
            | (String(_), String(_))
            | (Boolean(_), Boolean(_))
            | (Array(_), Array(_))
            | (Datetime(_), Datetime(_))
    );
    if ok {
        Ok(())
    } else {
        Err(KindMismatch {
            expected: old.type_str(),
            got: new.type_str(),
            value: new.to_string(),
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn tree() -> Value {
        toml::from_str(
            r#"
            speed_rpm = 300.0
            [bearings]
            support = "hertz-pedestal"
            [bearings.1]
            clearance_um = 10.0
            [[shaft.elements]]
            length_mm = 45.0
            [[shaft.elements]]
            length_mm = 60.0
            "#,
        )
        .unwrap()
    }

    #[test]
    fn numeric_segment_on_an_array_should_use_one_based_numbers() {
        let mut t = tree();
        apply(
            &mut t,
            &[Override::parse("shaft.elements.2.length_mm=120").unwrap()],
        )
        .unwrap();
        assert_eq!(t["shaft"]["elements"][1]["length_mm"].as_integer(), Some(120));
        assert_eq!(t["shaft"]["elements"][0]["length_mm"].as_float(), Some(45.0));
    }

    #[test]
    fn numeric_segment_on_a_table_should_address_the_numbered_key() {
        let mut t = tree();
        apply(&mut t, &[Override::parse("bearings.1.clearance_um=40").unwrap()]).unwrap();
        assert_eq!(t["bearings"]["1"]["clearance_um"].as_integer(), Some(40));
    }

    #[test]
    fn bare_words_should_become_strings() {
        let mut t = tree();
        apply(&mut t, &[Override::parse("bearings.support=linear").unwrap()]).unwrap();
        assert_eq!(t["bearings"]["support"].as_str(), Some("linear"));
    }

    #[test]
    fn element_zero_should_be_rejected_with_the_key() {
        let mut t = tree();
        let e = apply(
            &mut t,
            &[Override::parse("shaft.elements.0.length_mm=1").unwrap()],
        )
        .unwrap_err()
        .to_string();
        assert!(e.contains("shaft.elements.0.length_mm"), "{e}");
        assert!(e.contains("numbered from 1"), "{e}");
    }

    /// The message of the error an override gives on the bundled tree.
    fn error_of(set: &str) -> String {
        let mut t = tree();
        apply(&mut t, &[Override::parse(set).unwrap()])
            .unwrap_err()
            .to_string()
    }

    #[test]
    fn missing_intermediate_table_should_name_the_key() {
        let e = error_of("bearing.1.clearance_um=4");
        assert!(e.contains("bearing.1.clearance_um"), "{e}");
    }

    #[test]
    fn wrong_kind_of_value_should_be_rejected() {
        let e = error_of("speed_rpm=fast");
        assert!(e.contains("speed_rpm") && e.contains("expected a float"), "{e}");
    }

    #[test]
    fn missing_equals_sign_should_be_an_error() {
        assert!(Override::parse("speed_rpm").is_err());
    }
}
