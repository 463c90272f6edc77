//! The configuration reference (`docs/config.md`, printed by `launcher config --reference`):
//! every key of a run config with its type, default, the values the validator refuses, its unit
//! and what it does, generated from the schema itself so it cannot drift from the code.
//!
//! The schema is the config types: their fields give the keys and types, and their doc comments
//! (the one place each key is described) give the text. The sources of those types are embedded
//! and read here, so the reference needs no build step and no derive on every type. Defaults
//! come from the types' `Default` impls and the embedded default run; the refused values come
//! from running [`RunConfig::validate_with_memory`] on probes past each numeric key's ends, so
//! the bounds shown are the ones enforced.

use crate::config::RunConfig;
use std::collections::BTreeMap;
use std::fmt::Write as _;

/// The sources of every type a run config is made of (the `[run]`, `[actor]`, `[eval]`,
/// `[supervise]` and `[learner]` sections, and the simulation's `[env]`).
const SOURCES: &[(&str, &str)] = &[
    ("config/run.rs", include_str!("run.rs")),
    ("config/sections.rs", include_str!("sections.rs")),
    ("config/learner.rs", include_str!("learner.rs")),
    ("config/network.rs", include_str!("network.rs")),
    ("config/dqn.rs", include_str!("dqn.rs")),
    ("config/a2c.rs", include_str!("a2c.rs")),
    ("config/ppo.rs", include_str!("ppo.rs")),
    ("config/guard.rs", include_str!("guard.rs")),
    ("sim/config/mod.rs", include_str!("../sim/config/mod.rs")),
    (
        "sim/config/world.rs",
        include_str!("../sim/config/world.rs"),
    ),
    (
        "sim/config/robot.rs",
        include_str!("../sim/config/robot.rs"),
    ),
    (
        "sim/config/lidar.rs",
        include_str!("../sim/config/lidar.rs"),
    ),
    (
        "sim/config/observation.rs",
        include_str!("../sim/config/observation.rs"),
    ),
    (
        "sim/config/reward.rs",
        include_str!("../sim/config/reward.rs"),
    ),
    (
        "sim/config/episode.rs",
        include_str!("../sim/config/episode.rs"),
    ),
    // The network's activation and shuffle mode are the policy's types.
    ("policy/layout.rs", include_str!("../policy/layout.rs")),
];

/// A field of a struct or of an enum variant, as its source declares it.
#[derive(Debug, Clone, PartialEq)]
pub struct FieldDoc {
    /// The key (serde uses field names as they are here).
    pub name: String,
    /// The Rust type as written.
    pub ty: String,
    /// Its doc comment, joined into one paragraph.
    pub doc: String,
}

/// A variant of an enum.
#[derive(Debug, Clone, PartialEq)]
pub struct VariantDoc {
    /// Its name as written in a config (snake_case).
    pub name: String,
    /// Its doc comment.
    pub doc: String,
    /// Its fields (struct-like variants of `kind`-tagged enums).
    pub fields: Vec<FieldDoc>,
    /// The type it wraps (newtype variants of untagged enums), if it wraps one.
    pub wraps: Option<String>,
}

/// A config type.
#[derive(Debug, Clone, PartialEq)]
pub enum TypeDoc {
    /// A struct: a TOML table.
    Struct {
        /// Its doc comment.
        doc: String,
        /// Its fields.
        fields: Vec<FieldDoc>,
    },
    /// An enum: a string (unit variants), a `kind`-tagged table, or an untagged value.
    Enum {
        /// Its doc comment.
        doc: String,
        /// The tag key (`kind`) of a tagged enum.
        tag: Option<String>,
        /// Whether it is untagged (its value is one of the variants' types).
        untagged: bool,
        /// Its variants.
        variants: Vec<VariantDoc>,
    },
}

/// `CamelCase` as serde's `rename_all = "snake_case"` writes it.
fn snake(name: &str) -> String {
    let mut out = String::new();
    for (i, c) in name.chars().enumerate() {
        if c.is_ascii_uppercase() {
            if i > 0 {
                out.push('_');
            }
            out.push(c.to_ascii_lowercase());
        } else {
            out.push(c);
        }
    }
    out
}

/// `name: Type,` (with or without `pub`) as (name, type).
fn field_decl(line: &str) -> Option<(String, String)> {
    let t = line.trim().strip_prefix("pub ").unwrap_or(line.trim());
    let (name, ty) = t.split_once(": ")?;
    let ty = ty.trim().strip_suffix(',')?;
    if name.is_empty()
        || !name
            .chars()
            .all(|c| c.is_ascii_lowercase() || c.is_ascii_digit() || c == '_')
    {
        return None;
    }
    Some((name.to_string(), ty.to_string()))
}

/// Every `pub struct` and `pub enum` of `source` with its docs (rustfmt's layout: items at
/// column 0 closing with `}` there, fields and variants indented by 4, variant fields by 8).
pub fn parse_types(source: &str) -> BTreeMap<String, TypeDoc> {
    let mut out = BTreeMap::new();
    let lines: Vec<&str> = source.lines().collect();
    let mut docs: Vec<String> = Vec::new();
    let mut attrs: Vec<String> = Vec::new();
    let mut i = 0;
    while i < lines.len() {
        let line = lines[i];
        let t = line.trim_start();
        if let Some(d) = line.strip_prefix("///") {
            docs.push(d.trim().to_string());
        } else if line.starts_with("#[") {
            attrs.push(line.to_string());
        } else if let Some(rest) = line.strip_prefix("pub struct ") {
            let name = rest
                .split([' ', '{', '(', ';'])
                .next()
                .unwrap_or("")
                .to_string();
            if rest.trim_end().ends_with('{') {
                let (fields, end) = parse_fields(&lines, i + 1, 4);
                out.insert(
                    name,
                    TypeDoc::Struct {
                        doc: docs.join(" "),
                        fields,
                    },
                );
                i = end;
            }
            docs.clear();
            attrs.clear();
        } else if let Some(rest) = line.strip_prefix("pub enum ") {
            let name = rest.split([' ', '{']).next().unwrap_or("").to_string();
            let attr = attrs.join(" ");
            let tag = attr
                .split("tag = \"")
                .nth(1)
                .and_then(|r| r.split('"').next())
                .map(str::to_string);
            let untagged = attr.contains("untagged");
            let renamed = attr.contains("rename_all = \"snake_case\"");
            let doc = docs.join(" ");
            let (variants, end) = parse_variants(&lines, i + 1, renamed);
            out.insert(
                name,
                TypeDoc::Enum {
                    doc,
                    tag,
                    untagged,
                    variants,
                },
            );
            i = end;
            docs.clear();
            attrs.clear();
        } else if !t.is_empty() {
            docs.clear();
            attrs.clear();
        }
        i += 1;
    }
    out
}

/// The fields from line `start` at `indent` up to the closing brace one level out; returns them
/// and the index of that brace's line.
fn parse_fields(lines: &[&str], start: usize, indent: usize) -> (Vec<FieldDoc>, usize) {
    let pad = " ".repeat(indent);
    let close = " ".repeat(indent - 4);
    let mut fields = Vec::new();
    let mut docs: Vec<String> = Vec::new();
    let mut skip = false;
    let mut i = start;
    while i < lines.len() {
        let line = lines[i];
        if line.starts_with(&close) && line[close.len()..].starts_with('}') {
            return (fields, i);
        }
        if let Some(body) = line.strip_prefix(&pad) {
            if let Some(d) = body.strip_prefix("///") {
                docs.push(d.trim().to_string());
            } else if body.starts_with("#[") {
                // `skip` and `skip_deserializing` hide a key; `skip_serializing_if` does not.
                skip |= body.contains("serde(skip)") || body.contains("skip_deserializing");
            } else if body.starts_with("//") {
                // A plain comment between a field's doc and its declaration.
            } else if let Some((name, ty)) = field_decl(body) {
                if !skip {
                    fields.push(FieldDoc {
                        name,
                        ty,
                        doc: docs.join(" "),
                    });
                }
                docs.clear();
                skip = false;
            }
        }
        i += 1;
    }
    (fields, i)
}

/// The variants of an enum body from line `start`; returns them and the closing brace's index.
fn parse_variants(lines: &[&str], start: usize, renamed: bool) -> (Vec<VariantDoc>, usize) {
    let mut variants = Vec::new();
    let mut docs: Vec<String> = Vec::new();
    let mut i = start;
    while i < lines.len() {
        let line = lines[i];
        if line.starts_with('}') {
            return (variants, i);
        }
        if let Some(body) = line.strip_prefix("    ") {
            if let Some(d) = body.strip_prefix("///") {
                docs.push(d.trim().to_string());
            } else if body.starts_with("#[") || body.starts_with("//") || body.starts_with(' ') {
            } else {
                let name: String = body
                    .chars()
                    .take_while(|c| c.is_ascii_alphanumeric() || *c == '_')
                    .collect();
                let shown = if renamed { snake(&name) } else { name.clone() };
                let rest = &body[name.len()..];
                let mut v = VariantDoc {
                    name: shown,
                    doc: docs.join(" "),
                    fields: Vec::new(),
                    wraps: None,
                };
                if rest.trim_start().starts_with('{') {
                    let (fields, end) = parse_fields(lines, i + 1, 8);
                    v.fields = fields;
                    i = end;
                } else if let Some(inner) = rest.strip_prefix('(') {
                    v.wraps = inner.strip_suffix("),").map(str::to_string);
                }
                variants.push(v);
                docs.clear();
            }
        }
        i += 1;
    }
    (variants, i)
}

/// Every config type of [`SOURCES`], by name.
pub fn schema() -> BTreeMap<String, TypeDoc> {
    let mut all = BTreeMap::new();
    for (_, src) in SOURCES {
        all.extend(parse_types(src));
    }
    all
}

/// One row of the reference.
#[derive(Debug, Clone, PartialEq)]
pub struct KeyRow {
    /// The dotted key (`learner.dqn.lr`; `env.world.obstacles[].x` inside an array of tables).
    pub key: String,
    /// The value's type as a config writes it.
    pub ty: String,
    /// Its default (the types' `Default`), `None` where it has none of its own (inside an array,
    /// or a variant other than the default one).
    pub default: Option<String>,
    /// Its value in the embedded default run, where that differs from `default`.
    pub default_run: Option<String>,
    /// What the validator says of values past the key's ends, if it refuses any.
    pub refused: Vec<String>,
    /// The unit its doc names, if any.
    pub unit: Option<String>,
    /// What it does (its doc comment).
    pub doc: String,
}

/// The type inside `Option<..>`, `Vec<..>` or `Box<..>`, and whether it was a `Vec`.
fn strip(ty: &str) -> (&str, bool) {
    for (w, is_vec) in [("Option<", false), ("Vec<", true), ("Box<", false)] {
        if let Some(inner) = ty.strip_prefix(w).and_then(|r| r.strip_suffix('>')) {
            let (t, v) = strip(inner);
            return (t, v || is_vec);
        }
    }
    (ty, false)
}

/// How a config writes a value of Rust type `ty`.
fn toml_type(ty: &str, types: &BTreeMap<String, TypeDoc>) -> String {
    let scalar = |t: &str| -> String {
        match t {
            "f32" | "f64" => "float".into(),
            "u8" | "u16" | "u32" | "u64" | "usize" | "i32" | "i64" => "integer".into(),
            "bool" => "bool".into(),
            "String" => "string".into(),
            other => match types.get(other) {
                Some(TypeDoc::Enum {
                    untagged: true,
                    variants,
                    ..
                }) => variants
                    .iter()
                    .map(|v| match &v.wraps {
                        Some(w) => toml_type(w, types),
                        None => format!("\"{}\"", v.name),
                    })
                    .collect::<Vec<_>>()
                    .join(" or "),
                Some(TypeDoc::Enum { variants, .. }) => variants
                    .iter()
                    .map(|v| format!("\"{}\"", v.name))
                    .collect::<Vec<_>>()
                    .join(" | "),
                _ => other.to_string(),
            },
        }
    };
    if let Some(inner) = ty.strip_prefix('[').and_then(|r| r.strip_suffix(']')) {
        if let Some((t, n)) = inner.split_once("; ") {
            return format!("array of {n} {}s", scalar(t.trim()));
        }
    }
    if let Some(inner) = ty.strip_prefix('(').and_then(|r| r.strip_suffix(')')) {
        let parts: Vec<String> = inner.split(", ").map(scalar).collect();
        return format!("array [{}]", parts.join(", "));
    }
    let (base, is_vec) = strip(ty);
    let opt = ty.starts_with("Option<");
    let s = if base != ty {
        toml_type(base, types)
    } else {
        scalar(base)
    };
    let s = if is_vec { format!("array of {s}") } else { s };
    if opt {
        format!("{s}, optional")
    } else {
        s
    }
}

/// The value at dotted `key` in `root`, if there is one.
fn lookup<'a>(root: &'a toml::Value, key: &str) -> Option<&'a toml::Value> {
    key.split('.').try_fold(root, |node, part| node.get(part))
}

/// A TOML value as it is written in a config. An `f32` field serializes as the `f64` nearest
/// to it (0.15 as 0.15000000596046448); it is shown as the shortest decimal that reads back as
/// the same `f32`, which is what a config would write.
fn shown(v: &toml::Value) -> String {
    match v {
        toml::Value::Table(t) if t.is_empty() => "{}".into(),
        toml::Value::Float(x) => {
            let f = *x as f32;
            if f64::from(f) == *x && format!("{x}").len() > format!("{f}").len() {
                toml::Value::Float(format!("{f}").parse().unwrap_or(*x)).to_string()
            } else {
                v.to_string()
            }
        }
        toml::Value::Array(a) => {
            format!("[{}]", a.iter().map(shown).collect::<Vec<_>>().join(", "))
        }
        other => other.to_string(),
    }
}

/// A doc comment as plain Markdown: rustdoc links (`[`MAX_ACTORS`]`,
/// `[`crate::config::MAX_SECONDS`]`) become code spans with the item's name.
fn plain_doc(doc: &str) -> String {
    let mut out = String::new();
    let mut rest = doc;
    while let Some(at) = rest.find("[`") {
        out.push_str(&rest[..at]);
        let after = &rest[at + 2..];
        match after.find("`]") {
            Some(end) => {
                let name = &after[..end];
                let name = name.rsplit("::").next().unwrap_or(name);
                out.push('`');
                out.push_str(name);
                out.push('`');
                rest = &after[end + 2..];
            }
            None => {
                out.push_str("[`");
                rest = after;
            }
        }
    }
    out.push_str(rest);
    out
}

/// Units a doc comment names right after its first phrase (`Robot disc radius, m (default ...`).
const UNITS: &[&str] = &[
    "m/s",
    "rad/s",
    "ms",
    "s",
    "m",
    "rad",
    "degrees",
    "deg",
    "env steps",
    "updates",
    "steps",
];

/// The unit of `key`: its suffix's (`_s`, `_secs`, `_ms`, `_deg`), else the one its doc names.
fn unit_of_key(key: &str, doc: &str) -> Option<String> {
    let suffixed = [
        ("_ms", "ms"),
        ("_secs", "s"),
        ("_s", "s"),
        ("_deg", "degrees"),
    ];
    for (suffix, unit) in suffixed {
        if key.ends_with(suffix) {
            return Some(unit.into());
        }
    }
    unit_of(doc)
}

/// The unit named in `doc`, if one is.
fn unit_of(doc: &str) -> Option<String> {
    let first = doc.split(". ").next().unwrap_or(doc);
    for piece in first.split(", ").skip(1) {
        let word = piece
            .split([' ', '(', ';', '.'])
            .next()
            .unwrap_or("")
            .trim_end_matches(',');
        let two: String = piece.split(' ').take(2).collect::<Vec<_>>().join(" ");
        for u in UNITS {
            if word == *u || two.trim_end_matches([',', '.', ';']) == *u {
                return Some((*u).to_string());
            }
        }
    }
    None
}

/// What the validator says of `key = value` on the default run, if it refuses it for this key.
fn refusal(base: &RunConfig, key: &str, value: &str) -> Option<String> {
    let mut c = base.clone();
    let msg = match c.apply_overrides(&[format!("{key}={value}")]) {
        // A value the key's type cannot hold is refused by the type; the reference shows types.
        Err(_) => return None,
        Ok(()) => c.validate_with_memory(None).err()?.to_string(),
    };
    // Env keys are named relative to `[env]` (`lidar.num_rays = 5000: ...`).
    let short = key.strip_prefix("env.").unwrap_or(key);
    let at = msg
        .find(&format!("{key} = "))
        .or_else(|| msg.find(&format!("{short} = ")))?;
    let rest = &msg[at..];
    let reason = rest.split_once(": ")?.1;
    // Some reasons quote the probe's effect ("(now -0.01 m)"): the rule is the part without it.
    let rule = match (reason.find(" (now "), reason.rfind(')')) {
        (Some(a), Some(b)) if b > a => format!("{}{}", &reason[..a], &reason[b + 1..]),
        _ => reason.to_string(),
    };
    Some(rule)
}

/// Probes past each end of a numeric key: what the validator refuses there.
fn refused(base: &RunConfig, key: &str, ty: &str) -> Vec<String> {
    let probes: &[&str] = match ty {
        "integer" => &["0", "4294967295", "18446744073709551615"],
        "float" => &["-1.0", "0.0", "1e300", "nan"],
        "float, optional" => &["-1.0", "0.0", "1e300"],
        "integer, optional" => &["0", "4294967295"],
        _ => &[],
    };
    let mut out: Vec<String> = Vec::new();
    for p in probes {
        if let Some(r) = refusal(base, key, p) {
            if !out.contains(&r) {
                out.push(r);
            }
        }
    }
    out
}

/// Every key of a run config, in schema order.
pub fn rows() -> Vec<KeyRow> {
    let types = schema();
    let defaults = toml::Value::try_from(RunConfig::default()).ok();
    let run = RunConfig::embedded_default().ok();
    let run_toml = run.as_ref().and_then(|r| toml::Value::try_from(r).ok());
    let mut out = Vec::new();
    walk(
        &types,
        "RunConfig",
        "",
        false,
        &mut |key, ty, doc, in_array| {
            if let Some(same) = out.iter_mut().find(|r: &&mut KeyRow| r.key == key) {
                // A field several variants share (`speed` of both robot models): one row, each
                // variant's doc in it.
                same.doc = format!("{} {}", same.doc, plain_doc(doc));
                return;
            }
            let d = (!in_array)
                .then(|| defaults.as_ref().and_then(|v| lookup(v, key)).map(shown))
                .flatten();
            let r = (!in_array)
                .then(|| run_toml.as_ref().and_then(|v| lookup(v, key)).map(shown))
                .flatten();
            let refused = match (&run, in_array) {
                (Some(base), false) => refused(base, key, &ty),
                _ => Vec::new(),
            };
            out.push(KeyRow {
                key: key.to_string(),
                default_run: r.filter(|r| Some(r) != d.as_ref()),
                default: d,
                refused,
                unit: unit_of_key(key, doc),
                ty,
                doc: plain_doc(doc),
            });
        },
    );
    out
}

/// Visits every leaf key of type `name` under `prefix`.
fn walk(
    types: &BTreeMap<String, TypeDoc>,
    name: &str,
    prefix: &str,
    in_array: bool,
    f: &mut dyn FnMut(&str, String, &str, bool),
) {
    let Some(TypeDoc::Struct { fields, .. }) = types.get(name) else {
        return;
    };
    for fd in fields {
        let key = if prefix.is_empty() {
            fd.name.clone()
        } else {
            format!("{prefix}.{}", fd.name)
        };
        field(types, fd, &key, in_array, f);
    }
}

/// Visits one field: a table recurses, a `kind`-tagged enum gives its `kind` key and each
/// variant's keys, anything else is a leaf.
fn field(
    types: &BTreeMap<String, TypeDoc>,
    fd: &FieldDoc,
    key: &str,
    in_array: bool,
    f: &mut dyn FnMut(&str, String, &str, bool),
) {
    let (base, is_vec) = strip(&fd.ty);
    let (key, in_array) = if is_vec && types.contains_key(base) {
        (format!("{key}[]"), true)
    } else {
        (key.to_string(), in_array)
    };
    match types.get(base) {
        Some(TypeDoc::Struct { .. }) => walk(types, base, &key, in_array, f),
        Some(TypeDoc::Enum {
            tag: Some(tag),
            variants,
            ..
        }) => {
            let kinds: Vec<String> = variants.iter().map(|v| format!("\"{}\"", v.name)).collect();
            let mut doc = fd.doc.clone();
            for v in variants {
                let _ = write!(doc, " `{}`: {}", v.name, v.doc);
            }
            f(&format!("{key}.{tag}"), kinds.join(" | "), &doc, in_array);
            for v in variants {
                for vf in &v.fields {
                    let vkey = format!("{key}.{}", vf.name);
                    let mut vf = vf.clone();
                    vf.doc = format!("(`{tag} = \"{}\"`) {}", v.name, vf.doc);
                    field(types, &vf, &vkey, in_array, f);
                }
            }
        }
        _ => f(&key, toml_type(&fd.ty, types), &fd.doc, in_array),
    }
}

/// The reference's section of `key`: `[env.*]` and `[learner.*]` by their tables, the others by
/// their top-level table.
fn section_of(key: &str) -> String {
    match key.splitn(3, '.').collect::<Vec<_>>().as_slice() {
        [top @ ("env" | "learner"), sub, _] => format!("{top}.{}", sub.trim_end_matches("[]")),
        [top, ..] => top.to_string(),
        [] => String::new(),
    }
}

/// Escapes a table cell.
fn cell(s: &str) -> String {
    s.replace('|', "\\|").replace('\n', " ")
}

/// The reference as Markdown (`docs/config.md`).
pub fn markdown() -> String {
    let mut s = String::new();
    s.push_str(
        "# Configuration reference\n\n\
         Generated by `launcher config --reference` from the config types and their doc \
         comments (`core/src/config/`, `core/src/sim/config/`); the test command checks that \
         this file is current, so edit the doc comments, not this file.\n\n\
         A run config is TOML, layered: these defaults, then each `--config` file, then each \
         `--env` fragment under `[env]`, then each `--set key=value`. Without `--config` the \
         embedded default run (`configs/default.toml`) is the first layer; its values are in \
         the *default run* column where they differ. *Refused* is what the validator answers \
         for values past the key's ends (the run does not start, exit 2); a key inside an \
         array of tables (`[]`) or a variant (`kind = ...`) is checked the same way when set. \
         `kind` keys choose a variant; the keys marked with it apply only to that variant.\n",
    );
    let rows = rows();
    let mut section = String::new();
    for r in &rows {
        let sec = section_of(&r.key);
        if sec != section {
            section = sec;
            let _ = write!(
                s,
                "\n## `[{section}]`\n\n| key | type | default | default run | refused | unit | what it does |\n| --- | --- | --- | --- | --- | --- | --- |\n"
            );
        }
        let _ = writeln!(
            s,
            "| `{}` | {} | {} | {} | {} | {} | {} |",
            r.key,
            cell(&r.ty),
            r.default
                .as_deref()
                .map(|d| format!("`{}`", cell(d)))
                .unwrap_or_default(),
            r.default_run
                .as_deref()
                .map(|d| format!("`{}`", cell(d)))
                .unwrap_or_default(),
            cell(&r.refused.join("; ")),
            r.unit.as_deref().unwrap_or(""),
            cell(&r.doc),
        );
    }
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn structs_enums_and_their_docs_are_read_from_source() {
        let src = "/// A thing.\n#[derive(Debug)]\npub struct Thing {\n    /// Its size, m (default 1).\n    pub size: f32,\n    /// Hidden.\n    #[serde(skip)]\n    pub hidden: u32,\n    pub kind: Kind,\n}\n\n/// A kind.\n#[serde(tag = \"kind\", rename_all = \"snake_case\")]\npub enum Kind {\n    /// Round.\n    RoundOne {\n        /// Radius, m.\n        radius: f32,\n    },\n    /// Flat.\n    Flat,\n}\n";
        let t = parse_types(src);
        let Some(TypeDoc::Struct { doc, fields }) = t.get("Thing") else {
            panic!("{t:?}")
        };
        assert_eq!(doc, "A thing.");
        assert_eq!(fields.len(), 2, "{fields:?}");
        assert_eq!(fields[0].doc, "Its size, m (default 1).");
        assert_eq!(fields[1].ty, "Kind");
        let Some(TypeDoc::Enum { tag, variants, .. }) = t.get("Kind") else {
            panic!("{t:?}")
        };
        assert_eq!(tag.as_deref(), Some("kind"));
        assert_eq!(variants[0].name, "round_one");
        assert_eq!(variants[0].fields[0].name, "radius");
        assert_eq!(variants[1].name, "flat");
        assert_eq!(unit_of(&fields[0].doc).as_deref(), Some("m"));
    }

    #[test]
    fn every_key_of_the_default_config_is_in_the_reference_and_documented() {
        let rows = rows();
        let keys: Vec<&str> = rows.iter().map(|r| r.key.as_str()).collect();
        let mut missing = Vec::new();
        fn leaves(prefix: &str, v: &toml::Value, out: &mut Vec<String>) {
            match v {
                toml::Value::Table(t) if !t.is_empty() => {
                    for (k, v) in t {
                        let key = if prefix.is_empty() {
                            k.clone()
                        } else {
                            format!("{prefix}.{k}")
                        };
                        leaves(&key, v, out);
                    }
                }
                toml::Value::Array(a) if a.first().is_some_and(toml::Value::is_table) => {
                    for v in a {
                        leaves(&format!("{prefix}[]"), v, out);
                    }
                }
                _ => out.push(prefix.to_string()),
            }
        }
        let mut all = Vec::new();
        for cfg in [RunConfig::default(), RunConfig::embedded_default().unwrap()] {
            leaves("", &toml::Value::try_from(cfg).unwrap(), &mut all);
        }
        for k in &all {
            // An empty array of tables is documented by its element's keys (`paths[].x`).
            let as_array = format!("{k}[].");
            let known = keys.contains(&k.as_str()) || keys.iter().any(|r| r.starts_with(&as_array));
            if !known && !missing.contains(k) {
                missing.push(k.clone());
            }
        }
        assert!(
            missing.is_empty(),
            "keys missing from the reference: {missing:?}"
        );
        let undocumented: Vec<&str> = rows
            .iter()
            .filter(|r| r.doc.trim().is_empty())
            .map(|r| r.key.as_str())
            .collect();
        assert!(
            undocumented.is_empty(),
            "keys without a doc comment: {undocumented:?}"
        );
    }

    #[test]
    fn refused_values_are_the_validators_own_words() {
        let rows = rows();
        let get = |k: &str| {
            rows.iter()
                .find(|r| r.key == k)
                .unwrap_or_else(|| panic!("{k}"))
        };
        assert_eq!(
            get("actor.num_envs").refused,
            vec!["must be in 1..=4096".to_string()]
        );
        assert!(get("run.seed").refused.is_empty());
        assert_eq!(get("actor.send_timeout_ms").unit.as_deref(), Some("ms"));
        assert_eq!(get("run.max_actors").default.as_deref(), Some("64"));
        assert_eq!(get("run.name").default_run.as_deref(), Some("\"default\""));
    }

    #[test]
    fn docs_config_md_is_the_reference_of_this_code() {
        let path = concat!(env!("CARGO_MANIFEST_DIR"), "/../docs/config.md");
        let on_disk = std::fs::read_to_string(path).unwrap_or_default();
        assert!(
            on_disk == markdown(),
            "{path} is not current: regenerate it with `cargo run -p navfleet-launcher -- config --reference > docs/config.md`"
        );
    }
}
