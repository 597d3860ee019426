//! The calibrated machine file: the original text with only the free keys'
//! values replaced (format-preserving, `toml_edit`), every other line and
//! comment kept, and a comment line above each changed key saying where its
//! value came from. Pure: text in, text out.

use toml_edit::{DocumentMut, Item, Table, Value};

/// One value to write.
#[derive(Debug, Clone)]
pub struct Change {
    /// Dotted machine-file key (1-based numbers).
    pub key: String,
    pub value: f64,
    /// The comment put above the key (without the `# `).
    pub comment: String,
}

/// `text` with each change applied; errors name the key.
pub fn rewrite(text: &str, changes: &[Change]) -> Result<String, String> {
    let mut doc: DocumentMut = text
        .parse()
        .map_err(|e| format!("the machine file is not valid TOML: {e}"))?;
    for c in changes {
        let segs: Vec<&str> = c.key.split('.').collect();
        edit_table(doc.as_table_mut(), &segs, &number(c.value), &c.comment)
            .map_err(|m| format!("{}: {m}", c.key))?;
    }
    Ok(doc.to_string())
}

/// `x` as a TOML float with 7 significant digits.
pub fn number(x: f64) -> String {
    let sci = format!("{x:.6e}");
    let (mant, exp) = sci.split_once('e').unwrap_or((&sci, "0"));
    let mant = mant.trim_end_matches('0').trim_end_matches('.');
    let e: i32 = exp.parse().unwrap_or(0);
    if (-3..6).contains(&e) {
        let v: f64 = format!("{mant}e{e}").parse().unwrap_or(x);
        let s = format!("{v}");
        if s.contains('.') || s.contains('e') {
            s
        } else {
            format!("{s}.0")
        }
    } else if mant.contains('.') {
        format!("{mant}e{e}")
    } else {
        format!("{mant}.0e{e}")
    }
}

fn edit_table(t: &mut Table, segs: &[&str], new: &str, comment: &str) -> Result<(), String> {
    let (seg, rest) = segs.split_first().ok_or("empty key")?;
    let (mut key, item) = t
        .get_key_value_mut(seg)
        .ok_or_else(|| format!("`{seg}` is not in the machine file"))?;
    match item {
        Item::Table(sub) => edit_table(sub, rest, new, comment),
        Item::ArrayOfTables(a) => {
            let (n, rest) = index(rest)?;
            let len = a.len();
            let sub = a
                .get_mut(n - 1)
                .ok_or_else(|| format!("entry {n} does not exist (1 to {len})"))?;
            edit_table(sub, rest, new, comment)
        }
        Item::Value(v) => {
            edit_value(v, rest, new)?;
            let decor = key.leaf_decor_mut();
            let before = decor.prefix().and_then(|p| p.as_str()).unwrap_or("").to_string();
            let indent = before.rsplit('\n').next().unwrap_or("").to_string();
            let head = &before[..before.len() - indent.len()];
            decor.set_prefix(format!("{head}{indent}# {comment}\n{indent}"));
            Ok(())
        }
        Item::None => Err("no value".into()),
    }
}

fn index<'a>(segs: &'a [&'a str]) -> Result<(usize, &'a [&'a str]), String> {
    let (seg, rest) = segs.split_first().ok_or("the key ends at an array")?;
    let n: usize = seg
        .parse()
        .ok()
        .filter(|n| *n > 0)
        .ok_or_else(|| format!("`{seg}`: an array entry needs a 1-based number"))?;
    Ok((n, rest))
}

fn edit_value(v: &mut Value, segs: &[&str], new: &str) -> Result<(), String> {
    let Some((seg, rest)) = segs.split_first() else {
        if !matches!(v, Value::Float(_) | Value::Integer(_)) {
            return Err(format!("is a {}, not a number", v.type_name()));
        }
        let decor = v.decor().clone();
        let mut nv: Value = new.parse().map_err(|e| format!("cannot write {new}: {e}"))?;
        *nv.decor_mut() = decor;
        *v = nv;
        return Ok(());
    };
    match v {
        Value::InlineTable(t) => {
            let inner = t
                .get_mut(seg)
                .ok_or_else(|| format!("`{seg}` is not in the inline table"))?;
            edit_value(inner, rest, new)
        }
        Value::Array(a) => {
            let (n, rest) = index(segs)?;
            let len = a.len();
            let inner = a
                .get_mut(n - 1)
                .ok_or_else(|| format!("entry {n} does not exist (1 to {len})"))?;
            edit_value(inner, rest, new)
        }
        _ => Err(format!("`{seg}`: the key goes inside a value")),
    }
}
